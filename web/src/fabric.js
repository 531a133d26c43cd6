/**
 * @module fabric
 * The fabric stretch (paper section III.B) for live feedback while dragging a location: the
 * same algorithm as the server's `rovermap.fabric.stretch` (the authority), on typed arrays.
 *
 * Paths are `Float64Array`s of interleaved site metres `[x0, y0, x1, y1, ...]` (x east,
 * y north). Anchors are a sorted `Int32Array` (or array) of point indices and a `Float64Array`
 * of their corrected positions, interleaved. The start of the traverse is an implicit anchor at
 * its reported position unless corrected: use {@link withStart} to add it.
 *
 * Between consecutive anchors a < b (reported Oa, Ob, corrected Ca, Cb; d = Ob - Oa,
 * e = Cb - Ca, u = d/|d|, k = |e|/|d|, R the rotation from d to e), point i with v = Oi - Oa
 * moves to S = Ca + R(v + (k - 1)(v.u)u) (rotation + stretch along the chord). Where the chord
 * is short compared with the driven path (rho = |d| / path length), S is blended with the
 * arc-length translation Q = Ca + v + t(e - d), t = arc-length fraction, with weight
 * w = smoothstep((rho - lo)/(hi - lo)); w = 0 when |d| < 1e-6 m. Points after the last anchor
 * move rigidly with it. See the Python module docstring for why.
 *
 * @example
 * import { stretch, withStart, restretchAround } from "./fabric.js";
 * const reported = new Float64Array([0, 0, 5, 0, 10, 0, 11, 0]);
 * const { idx, xy } = withStart(reported, [2], [12, 2]);
 * const corrected = stretch(reported, idx, xy);     // [0,0, 6,1, 12,2, 13,2]
 * xy[2] = 14;                                       // drag point 2 further east
 * restretchAround(reported, corrected, idx, xy, 2); // updates only points 0..3
 */

/** Chord/path-length ratios between which the stretch blends in (same as the server). */
export const CHORD_RATIO = Object.freeze([0.5, 0.9]);

/** Chords shorter than this (metres) use the arc-length translation only. */
export const MIN_CHORD_M = 1e-6;

/**
 * Anchor arrays that start at index 0: prepend the start of the traverse at its reported
 * position unless index 0 is already an anchor.
 * @param {Float64Array} reported interleaved reported path
 * @param {ArrayLike<number>} idx sorted anchor point indices
 * @param {ArrayLike<number>} xy interleaved corrected anchor positions
 * @returns {{idx: Int32Array, xy: Float64Array}}
 */
export function withStart(reported, idx, xy) {
  const m = idx.length;
  if (reported.length === 0 || (m > 0 && idx[0] === 0)) {
    return { idx: Int32Array.from(idx), xy: Float64Array.from(xy) };
  }
  const outIdx = new Int32Array(m + 1);
  const outXy = new Float64Array(2 * (m + 1));
  outXy[0] = reported[0];
  outXy[1] = reported[1];
  for (let j = 0; j < m; j++) {
    outIdx[j + 1] = idx[j];
    outXy[2 * j + 2] = xy[2 * j];
    outXy[2 * j + 3] = xy[2 * j + 1];
  }
  return { idx: outIdx, xy: outXy };
}

/**
 * 3x^2 - 2x^3 of x clipped to [0, 1].
 * @param {number} x
 * @returns {number}
 */
function smoothstep(x) {
  const c = x < 0 ? 0 : x > 1 ? 1 : x;
  return c * c * (3 - 2 * c);
}

/**
 * Stretch one segment in place: points a .. b-1 of `out` for anchors a -> (cax, cay) and
 * b -> (cbx, cby); `b < 0` means "to the end of the path" (a rigid translation).
 * @param {Float64Array} reported interleaved reported path
 * @param {number} a first point index (an anchor)
 * @param {number} b next anchor index, or -1 for the tail after the last anchor
 * @param {number} cax corrected x of anchor a
 * @param {number} cay corrected y of anchor a
 * @param {number} cbx corrected x of anchor b (ignored when b < 0)
 * @param {number} cby corrected y of anchor b (ignored when b < 0)
 * @param {Float64Array} out interleaved output path (same length as reported)
 * @param {ArrayLike<number>} [chordRatio] [lo, hi] blend window, default {@link CHORD_RATIO}
 */
export function stretchSegment(reported, a, b, cax, cay, cbx, cby, out, chordRatio = CHORD_RATIO) {
  const oax = reported[2 * a];
  const oay = reported[2 * a + 1];
  if (b < 0) {
    const tx = cax - oax;
    const ty = cay - oay;
    for (let i = 2 * a; i < reported.length; i += 2) {
      out[i] = reported[i] + tx;
      out[i + 1] = reported[i + 1] + ty;
    }
    out[2 * a] = cax;
    out[2 * a + 1] = cay;
    return;
  }
  const dx = reported[2 * b] - oax;
  const dy = reported[2 * b + 1] - oay;
  const ex = cbx - cax;
  const ey = cby - cay;
  // sqrt, not Math.hypot: hypot is ~6x slower in V8 (a 25,000-point segment took 4.8 ms, now
  // 0.8 ms), and these squares of metre-scale differences cannot overflow
  const dl = Math.sqrt(dx * dx + dy * dy);
  const el = Math.sqrt(ex * ex + ey * ey);
  let length = 0;
  for (let i = a; i < b; i++) {
    const stepX = reported[2 * i + 2] - reported[2 * i];
    const stepY = reported[2 * i + 3] - reported[2 * i + 1];
    length += Math.sqrt(stepX * stepX + stepY * stepY);
  }
  const lo = chordRatio[0];
  const hi = chordRatio[1];
  const rho = length > 0 ? dl / length : 1;
  let w = hi <= lo ? (rho >= lo ? 1 : 0) : smoothstep((rho - lo) / (hi - lo));
  const safe = dl >= MIN_CHORD_M;
  if (!safe) w = 0;
  const ux = safe ? dx / dl : 0;
  const uy = safe ? dy / dl : 0;
  const k = safe ? el / dl : 1;
  let cos = 1;
  let sin = 0;
  if (safe && el > 0) {
    const c = dx * ex + dy * ey;
    const s = dx * ey - dy * ex;
    const n = Math.sqrt(c * c + s * s);
    if (n > 0) {
      cos = c / n;
      sin = s / n;
    }
  }
  const km1 = k - 1;
  const ddx = ex - dx;
  const ddy = ey - dy;
  const nrows = b - a;
  let s = 0;
  out[2 * a] = cax;
  out[2 * a + 1] = cay;
  for (let i = a + 1; i < b; i++) {
    const px = reported[2 * i];
    const py = reported[2 * i + 1];
    const stepX = px - reported[2 * i - 2];
    const stepY = py - reported[2 * i - 1];
    s += Math.sqrt(stepX * stepX + stepY * stepY);
    const vx = px - oax;
    const vy = py - oay;
    const dot = (vx * ux + vy * uy) * km1;
    const sx = vx + dot * ux;
    const sy = vy + dot * uy;
    const rx = cos * sx - sin * sy;
    const ry = sin * sx + cos * sy;
    const t = length > 0 ? s / length : (i - a) / nrows;
    const qx = vx + t * ddx;
    const qy = vy + t * ddy;
    out[2 * i] = cax + w * rx + (1 - w) * qx;
    out[2 * i + 1] = cay + w * ry + (1 - w) * qy;
  }
}

/**
 * The corrected path through all anchors.
 * @param {Float64Array} reported interleaved reported path (n points, 2n values)
 * @param {ArrayLike<number>} idx sorted anchor indices (the start is added if missing)
 * @param {ArrayLike<number>} xy interleaved corrected anchor positions
 * @param {Float64Array} [out] output buffer (allocated when omitted)
 * @param {ArrayLike<number>} [chordRatio] [lo, hi] blend window, default {@link CHORD_RATIO}
 * @returns {Float64Array} the corrected path, interleaved
 */
export function stretch(reported, idx, xy, out, chordRatio = CHORD_RATIO) {
  const n = reported.length >> 1;
  const res = out || new Float64Array(reported.length);
  if (n === 0) return res;
  const anc = withStart(reported, idx, xy);
  const m = anc.idx.length;
  for (let j = 0; j < m; j++) {
    const a = anc.idx[j];
    if (a < 0 || a >= n || (j > 0 && a <= anc.idx[j - 1])) {
      throw new RangeError(`anchor index ${a} out of range or not sorted (n = ${n})`);
    }
    const b = j + 1 < m ? anc.idx[j + 1] : -1;
    stretchSegment(reported, a, b, anc.xy[2 * j], anc.xy[2 * j + 1],
      b < 0 ? 0 : anc.xy[2 * j + 2], b < 0 ? 0 : anc.xy[2 * j + 3], res, chordRatio);
  }
  return res;
}

/**
 * Recompute in place only the two segments touching a moved anchor (live dragging).
 * `idx`/`xy` are the full anchor arrays starting at 0 (see {@link withStart}) and already hold
 * the anchor's new position; `movedIdx` is the moved anchor's point index (which must be in
 * `idx`). Points from the previous anchor up to the next one change (to the end of the path
 * when it is the last anchor).
 * @param {Float64Array} reported interleaved reported path
 * @param {Float64Array} corrected interleaved corrected path, updated in place
 * @param {ArrayLike<number>} idx sorted anchor indices, starting at 0
 * @param {ArrayLike<number>} xy interleaved corrected anchor positions
 * @param {number} movedIdx point index of the moved anchor
 * @param {ArrayLike<number>} [chordRatio] [lo, hi] blend window, default {@link CHORD_RATIO}
 * @returns {[number, number]} the changed point range [lo, hi)
 */
export function restretchAround(reported, corrected, idx, xy, movedIdx, chordRatio = CHORD_RATIO) {
  const n = reported.length >> 1;
  const m = idx.length;
  let lo = 0;
  let hi = m - 1;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (idx[mid] < movedIdx) lo = mid + 1;
    else hi = mid;
  }
  const k = lo;
  if (m === 0 || idx[k] !== movedIdx) {
    throw new RangeError(`point ${movedIdx} is not an anchor`);
  }
  for (let j = Math.max(k - 1, 0); j <= k; j++) {
    const a = idx[j];
    const b = j + 1 < m ? idx[j + 1] : -1;
    stretchSegment(reported, a, b, xy[2 * j], xy[2 * j + 1],
      b < 0 ? 0 : xy[2 * j + 2], b < 0 ? 0 : xy[2 * j + 3], corrected, chordRatio);
  }
  return [idx[Math.max(k - 1, 0)], k + 1 < m ? idx[k + 1] : n];
}
