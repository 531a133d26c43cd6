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
 * vertices matter: the browser strokes every one (round joins).  The cone is kept as its two
 * edge vectors and tested with cross products (no trigonometry: at 5 % zoom every one of a
 * 50,000-point path is in view).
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
  // The cone of allowed directions from A, as its two edge vectors: clockwise edge (rx, ry)
  // and counter-clockwise edge (kx, ky); a direction u is inside when
  // cross(r, u) >= 0 and cross(u, k) >= 0 (the cone is always narrower than pi).
  let cone = false;
  let rx = 0;
  let ry = 0;
  let kx = 0;
  let ky = 0;
  let rmax = 0;
  let px = 0;
  let py = 0;
  // restart the cone at A = (ax, ay) with the point (qx, qy)
  const start = (/** @type {number} */ qx, /** @type {number} */ qy) => {
    const dx = qx - ax;
    const dy = qy - ay;
    const r = Math.sqrt(dx * dx + dy * dy);
    rmax = r;
    cone = r > tol;
    if (cone) {
      // the tangents from A to the circle of radius tol about Q: rotate d by -/+ asin(tol/r)
      const sn = tol / r;
      const cs = Math.sqrt(1 - sn * sn);
      rx = (dx * cs + dy * sn) / r;
      ry = (dy * cs - dx * sn) / r;
      kx = (dx * cs - dy * sn) / r;
      ky = (dy * cs + dx * sn) / r;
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
            const sn = tol / r;
            const cs = Math.sqrt(1 - sn * sn);
            const qrx = (dx * cs + dy * sn) / r;   // Q's own cone edges
            const qry = (dy * cs - dx * sn) / r;
            const qkx = (dx * cs - dy * sn) / r;
            const qky = (dy * cs + dx * sn) / r;
            if (!cone) {
              [rx, ry, kx, ky] = [qrx, qry, qkx, qky];
              cone = true;
            } else if (rx * dy - ry * dx >= 0 && dx * ky - dy * kx >= 0) {
              // Q's direction is in the cone: narrow it to Q's cone
              if (rx * qry - ry * qrx > 0) {
                rx = qrx;
                ry = qry;
              }
              if (qkx * ky - qky * kx > 0) {
                kx = qkx;
                ky = qky;
              }
            } else {
              keep = false;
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
 * @param {boolean} [clear]  Clear the canvas first (default).
 * @param {ReadonlyArray<{color: string, width: number, dash?: number[]}>} [styles]  The
 *   strokes, bottom first (default: the halo and the white line).
 * @returns {number} Vertices drawn per stroke.
 */
export function strokePath(ctx, flat, n, tf, pr, w, h, clear = true, styles = [HALO, LINE]) {
  if (clear) {
    ctx.clearRect(0, 0, w, h);
  }
  ctx.lineJoin = 'round';
  ctx.lineCap = 'round';
  // traced once (a Path2D), stroked twice
  const path = new Path2D();
  const widest = Math.max(...styles.map((st) => st.width));
  const drawn = tracePath(path, flat, n, tf, pr, w, h, widest * pr, TOLERANCE_PX);
  for (const { color, width, dash } of styles) {
    ctx.strokeStyle = color;
    ctx.lineWidth = width * pr;
    ctx.setLineDash(dash ? dash.map((v) => v * pr) : []);
    ctx.stroke(path);
  }
  ctx.setLineDash([]);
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
