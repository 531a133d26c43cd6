/**
 * @module mosaics/rotation
 * A mosaic turned about its location (issue 13 item 3): a correction may carry a heading
 * (`events.heading_deg`), and the location's mosaic is then drawn rotated about the location by
 * `heading_deg - reported heading` degrees clockwise (`GET /api/traverse` `mosaic_rotations`,
 * src/rovermap/localize/run.py `mosaic_rotations`).  The one place with that maths: the
 * planner's footprints (planner.js), the painter's canvas transform (painter.js) and the
 * proposals' ghost (proposals.js) all use it.
 *
 * Site frame: x east, y north; a rotation by `deg` clockwise (as a compass heading) about
 * centre c takes v = p - c to c + (vx cos t + vy sin t, -vx sin t + vy cos t), t = deg in
 * radians.  On a canvas (y down, the view not rotated) the same turn is `ctx.rotate(t)`: the
 * canvas's positive angle is clockwise on screen.
 */

/**
 * Degrees to radians.
 * @param {number} deg
 * @returns {number}
 */
export function radians(deg) {
  return (deg * Math.PI) / 180;
}

/**
 * Point `p` turned `deg` degrees clockwise about `c` (site metres, y north).
 * @param {number[]} p
 * @param {number[]} c
 * @param {number} deg
 * @returns {number[]}
 */
export function rotatePoint(p, c, deg) {
  const t = radians(deg);
  const cs = Math.cos(t);
  const sn = Math.sin(t);
  const dx = p[0] - c[0];
  const dy = p[1] - c[1];
  return [c[0] + dx * cs + dy * sn, c[1] - dx * sn + dy * cs];
}

/**
 * Bounding box of box `b` turned `deg` degrees clockwise about `c`: the smallest axis-aligned
 * box holding the turned rectangle (its four turned corners).  `deg` 0: `b` itself.
 * @param {number[]} b  [xmin, ymin, xmax, ymax]
 * @param {number[]} c
 * @param {number} deg
 * @returns {number[]} [xmin, ymin, xmax, ymax]
 */
export function rotatedBounds(b, c, deg) {
  if (!deg) {
    return b;
  }
  const t = radians(deg);
  const cs = Math.abs(Math.cos(t));
  const sn = Math.abs(Math.sin(t));
  // the turned box's centre, and its half sizes |R| h (R the rotation matrix, h the half sizes)
  const [mx, my] = rotatePoint([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2], c, deg);
  const hw = (b[2] - b[0]) / 2;
  const hh = (b[3] - b[1]) / 2;
  const ex = hw * cs + hh * sn;
  const ey = hw * sn + hh * cs;
  return [mx - ex, my - ey, mx + ex, my + ey];
}

/**
 * Move a canvas's origin to pixel (x, y) and turn its axes `deg` degrees clockwise on screen:
 * what is drawn next at (u, v) lands at the pixel (x, y) + R (u, v).  The caller saves and
 * restores the context around it.
 * @param {CanvasRenderingContext2D} ctx
 * @param {number} x
 * @param {number} y
 * @param {number} deg
 */
export function turnAbout(ctx, x, y, deg) {
  ctx.translate(x, y);
  if (deg) {
    ctx.rotate(radians(deg));
  }
}
