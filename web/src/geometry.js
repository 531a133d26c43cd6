/**
 * @module geometry
 * Plane geometry in site metres (x east, y north) for the ruler and hit tests.  Pure.
 */

/**
 * Euclidean distance in metres.
 * @param {number[]} a  [x, y]
 * @param {number[]} b  [x, y]
 * @returns {number}
 */
export function distance(a, b) {
  return Math.hypot(b[0] - a[0], b[1] - a[1]);
}

/**
 * Bearing from a to b in degrees clockwise from (grid) north, in [0, 360).
 * @param {number[]} a  [x, y]
 * @param {number[]} b  [x, y]
 * @returns {number}
 */
export function bearing(a, b) {
  const deg = (Math.atan2(b[0] - a[0], b[1] - a[1]) * 180) / Math.PI;
  const d = (deg + 360) % 360;
  return d === 360 ? 0 : d;
}

/**
 * Index (into `indices`) of the point of a flat [x0, y0, x1, y1, ...] array nearest to (x, y)
 * among those listed in `indices`, within `tolerance` metres; -1 when none is that close.
 * @param {ArrayLike<number>} flat
 * @param {ArrayLike<number>} indices  Point indices to consider.
 * @param {number} x
 * @param {number} y
 * @param {number} tolerance
 * @returns {number} A position in `indices`, or -1.
 */
export function nearest(flat, indices, x, y, tolerance) {
  let best = -1;
  let bestD = tolerance * tolerance;
  for (let k = 0; k < indices.length; k++) {
    const i = indices[k];
    const dx = flat[2 * i] - x;
    const dy = flat[2 * i + 1] - y;
    const d = dx * dx + dy * dy;
    if (d <= bestD) {
      bestD = d;
      best = k;
    }
  }
  return best;
}
