/**
 * @module pathtrace
 * The traverse's drawing rules (pathlayer.js), pure functions of a canvas context, the flat
 * path and the map's coordinate-to-pixel transform; no imports, so node tests load them.
 */

/** The diamonds' look (paper II: a diamond at each location with 3+ stereo pairs), CSS px. */
export const DIAMOND = Object.freeze({ fill: '#ffffff', stroke: '#000000', radius: 6 });
/** The selected location's diamond. */
export const SELECTED = Object.freeze({ fill: '#ffeb3b', stroke: '#000000', radius: 9 });

/** The line's look: a dark halo under a white line, CSS pixels. */
export const HALO = Object.freeze({ color: 'rgba(0,0,0,0.55)', width: 4 });
export const LINE = Object.freeze({ color: '#ffffff', width: 2 });
/** Simplification tolerance, device pixels (OpenLayers simplifies lines by half a pixel). */
export const TOLERANCE_PX = 0.5;

/**
 * @typedef {Object} PathSink  What {@link tracePath} draws into (a `Path2D` or a context).
 * @property {(x: number, y: number) => void} moveTo
 * @property {(x: number, y: number) => void} lineTo
 */

/**
 * Trace the part of a polyline that can be seen on a `w` x `h` pixel canvas, simplified to
 * within `tol` pixels.
 *
 * Point i is mapped to pixels by the affine transform `tf` = [a, b, c, d, e, f]
 * (px = a x + c y + e, py = b x + d y + f, as `ol/transform`) times `pr`.  A segment is kept
 * when its pixel bounding box meets the canvas grown by `margin` on each side; a run of kept
 * segments starts with `moveTo` at its first point and ends with its last point.
 *
 * Within a run the vertices are thinned in one pass with the cone ("sleeve") rule.  From the
 * last emitted vertex A, a point P at distance r_P > tol allows the directions within
 * asin(tol / r_P) of its own: a segment from A in such a direction passes within tol of P.
 * The cone is the intersection of these over the points since A.  A later point Q may end
 * the segment (replace the held vertex) when its direction lies in the cone and no earlier
 * point is farther from A (r_Q >= max r_P, so each P projects inside AQ); else the held
 * vertex is emitted and becomes A.  So every skipped point is within `tol` pixels of a drawn
 * segment (as OpenLayers' Douglas-Peucker at half a pixel, but in one O(n) pass).  Fewer
 * vertices matter: the browser strokes every one (round joins).
 * @param {PathSink} sink
 * @param {Float64Array} flat  Interleaved [x0, y0, x1, y1, ...] map coordinates.
 * @param {number} n           Number of points.
 * @param {ArrayLike<number>} tf  coordinate-to-pixel transform (CSS pixels).
 * @param {number} pr          Device pixel ratio.
 * @param {number} w           Canvas width, device pixels.
 * @param {number} h           Canvas height, device pixels.
 * @param {number} margin      Extra pixels around the canvas (half the widest stroke or more).
 * @param {number} tol         Simplification tolerance, device pixels (0: every vertex).
 * @returns {number} The number of vertices emitted.
 */
export function tracePath(sink, flat, n, tf, pr, w, h, margin, tol) {
  const a = tf[0] * pr;
  const b = tf[1] * pr;
  const c = tf[2] * pr;
  const d = tf[3] * pr;
  const e = tf[4] * pr;
  const f = tf[5] * pr;
  const x0 = -margin;
  const y0 = -margin;
  const x1 = w + margin;
  const y1 = h + margin;
  let emitted = 0;
  let open = false;   // inside a run
  let ax = 0;         // last emitted vertex
  let ay = 0;
  let lx = 0;         // last point seen in the run, not emitted yet when `held`
  let ly = 0;
  let held = false;
  let cone = false;   // the cone [lo, hi] of allowed directions from A (radians)
  let lo = 0;
  let hi = 0;
  let rmax = 0;
  let px = 0;
  let py = 0;
  // restart the cone at A = (ax, ay) with the point (qx, qy)
  const start = (/** @type {number} */ qx, /** @type {number} */ qy) => {
    const r = Math.sqrt((qx - ax) * (qx - ax) + (qy - ay) * (qy - ay));
    rmax = r;
    if (r > tol) {
      const t = Math.atan2(qy - ay, qx - ax);
      const s = Math.asin(tol / r);
      lo = t - s;
      hi = t + s;
      cone = true;
    } else {
      cone = false;
    }
  };
  for (let i = 0; i < n; i++) {
    const x = flat[2 * i];
    const y = flat[2 * i + 1];
    const qx = a * x + c * y + e;
    const qy = b * x + d * y + f;
    if (i > 0) {
      const visible = !((px < x0 && qx < x0) || (px > x1 && qx > x1) ||
        (py < y0 && qy < y0) || (py > y1 && qy > y1));
      if (visible) {
        if (!open) {
          sink.moveTo(px, py);
          emitted++;
          ax = px;
          ay = py;
          open = true;
          start(qx, qy);
        } else {
          const dx = qx - ax;
          const dy = qy - ay;
          const r = Math.sqrt(dx * dx + dy * dy);
          // Q may end the segment only if no point since A lies beyond it (r >= rmax) and
          // its direction is in every cone so far; then its own cone narrows the cone.
          let keep = r <= tol ? rmax <= tol : r >= rmax;
          if (keep && r > tol) {
            const t = Math.atan2(dy, dx);
            const s = Math.asin(tol / r);
            if (!cone) {
              lo = t - s;
              hi = t + s;
              cone = true;
            } else {
              // t relative to the cone's centre, in (-pi, pi]
              const mid = (lo + hi) / 2;
              let u = t - mid;
              u -= 2 * Math.PI * Math.round(u / (2 * Math.PI));
              if (u >= lo - mid && u <= hi - mid) {
                lo = mid + Math.max(lo - mid, u - s);
                hi = mid + Math.min(hi - mid, u + s);
              } else {
                keep = false;
              }
            }
          }
          if (keep) {
            rmax = Math.max(rmax, r);
          } else {
            sink.lineTo(lx, ly);
            emitted++;
            ax = lx;
            ay = ly;
            start(qx, qy);
          }
        }
        lx = qx;
        ly = qy;
        held = true;
      } else if (open) {
        if (held) {
          sink.lineTo(lx, ly);
          emitted++;
          held = false;
        }
        open = false;
      }
    }
    px = qx;
    py = qy;
  }
  if (open && held) {
    sink.lineTo(lx, ly);
    emitted++;
  }
  return emitted;
}

/**
 * Clear `ctx` and stroke the path on it: the dark halo, then the white line (paper II: the
 * rover's path as a white line).
 * @param {CanvasRenderingContext2D} ctx
 * @param {Float64Array} flat
 * @param {number} n
 * @param {ArrayLike<number>} tf  coordinate-to-pixel transform (CSS pixels).
 * @param {number} pr
 * @param {number} w
 * @param {number} h
 * @returns {number} Vertices drawn per stroke.
 */
export function strokePath(ctx, flat, n, tf, pr, w, h) {
  ctx.clearRect(0, 0, w, h);
  ctx.lineJoin = 'round';
  ctx.lineCap = 'round';
  let drawn = 0;
  for (const { color, width } of [HALO, LINE]) {
    ctx.strokeStyle = color;
    ctx.lineWidth = width * pr;
    ctx.beginPath();
    drawn = tracePath(ctx, flat, n, tf, pr, w, h, HALO.width * pr, TOLERANCE_PX);
    ctx.stroke();
  }
  return drawn;
}

/**
 * Draw a diamond (a square on its corner, radius `r` device pixels from centre to corner) at
 * each listed path point that can be seen on the canvas; one fill and one stroke for all.
 * @param {CanvasRenderingContext2D} ctx
 * @param {Float64Array} flat  The path, interleaved.
 * @param {ArrayLike<number>} idx  Point indices.
 * @param {ArrayLike<number>} tf  coordinate-to-pixel transform (CSS pixels).
 * @param {number} pr
 * @param {number} w
 * @param {number} h
 * @param {{fill: string, stroke: string, radius: number}} style
 * @returns {number} Diamonds drawn.
 */
export function drawDiamonds(ctx, flat, idx, tf, pr, w, h, style) {
  const r = style.radius * pr;
  const m = r + pr;
  let drawn = 0;
  ctx.beginPath();
  for (let k = 0; k < idx.length; k++) {
    const i = idx[k];
    const x = flat[2 * i];
    const y = flat[2 * i + 1];
    const px = (tf[0] * x + tf[2] * y + tf[4]) * pr;
    const py = (tf[1] * x + tf[3] * y + tf[5]) * pr;
    if (px < -m || px > w + m || py < -m || py > h + m) {
      continue;
    }
    ctx.moveTo(px, py - r);
    ctx.lineTo(px + r, py);
    ctx.lineTo(px, py + r);
    ctx.lineTo(px - r, py);
    ctx.closePath();
    drawn++;
  }
  if (drawn) {
    ctx.fillStyle = style.fill;
    ctx.fill();
    ctx.lineJoin = 'miter';
    ctx.strokeStyle = style.stroke;
    ctx.lineWidth = pr;
    ctx.stroke();
  }
  return drawn;
}
