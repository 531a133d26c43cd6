/**
 * @module anchors
 * The anchors of a move: the corrected locations plus the start of the traverse (an implicit
 * anchor, as in rovermap.fabric) plus the location being moved.  Pure.
 */

/**
 * Anchor arrays for moving location `idx`: sorted indices starting at 0 (the start of the
 * traverse is an implicit anchor at its current position) and their positions, with `idx`
 * included; `moved` is idx's position in them.
 * @param {Map<number, number[]>} anchors  Corrected locations.
 * @param {Float64Array} corrected         Current path, flat.
 * @param {number} idx
 * @returns {{anchorIdx: Int32Array, anchorXY: Float64Array, moved: number}}
 */
export function anchorsFor(anchors, corrected, idx) {
  const set = new Set(anchors.keys());
  set.add(0);
  set.add(idx);
  const sorted = [...set].sort((a, b) => a - b);
  const anchorIdx = Int32Array.from(sorted);
  const anchorXY = new Float64Array(2 * sorted.length);
  sorted.forEach((i, k) => {
    const a = anchors.get(i);
    anchorXY[2 * k] = a ? a[0] : corrected[2 * i];
    anchorXY[2 * k + 1] = a ? a[1] : corrected[2 * i + 1];
  });
  return { anchorIdx, anchorXY, moved: sorted.indexOf(idx) };
}
