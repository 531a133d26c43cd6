/**
 * @module coords
 * Site-frame metres <-> planetocentric lon/lat, with the equirectangular (eqc) parameters the
 * server sends in `GET /api/site` (`frame.eqc`, `frame.origin`).  No projection library needed.
 *
 * The site frame (see src/rovermap/body.py) counts metres from the projected reference point
 * `origin = [E0, N0]`:
 *
 *     E = R cos(lat_ts) (lon - lon_c) + false_easting        x = E - E0   (east)
 *     N = R lat + false_northing                             y = N - N0   (north)
 *
 * with angles in radians.  Conventions: x east, y north; lon east, lat planetocentric, degrees.
 */

const DEG = Math.PI / 180;

/**
 * @typedef {Object} Frame
 * @property {number} radius  Sphere radius R in metres.
 * @property {number} latTs   Latitude of true scale, degrees.
 * @property {number} lonC    Central meridian, degrees.
 * @property {number} fe      False easting, metres.
 * @property {number} fn      False northing, metres.
 * @property {number} e0      Projected easting of the site origin (x = 0), metres.
 * @property {number} n0      Projected northing of the site origin (y = 0), metres.
 */

/**
 * Build a {@link Frame} from the `frame` object of `GET /api/site`.
 * @param {{origin: number[], eqc: {radius_m: number, lat_ts: number, lon_c: number,
 *   false_easting?: number, false_northing?: number} | null}} siteFrame
 * @returns {Frame}
 */
export function makeFrame(siteFrame) {
  const eqc = siteFrame.eqc;
  if (!eqc) {
    throw new Error('the site CRS is not equirectangular: lon/lat cannot be shown');
  }
  return {
    radius: eqc.radius_m,
    latTs: eqc.lat_ts,
    lonC: eqc.lon_c,
    fe: eqc.false_easting ?? 0,
    fn: eqc.false_northing ?? 0,
    e0: siteFrame.origin[0],
    n0: siteFrame.origin[1],
  };
}

/**
 * Site metres -> [lon, lat] degrees.
 * @param {Frame} f
 * @param {number} x  Metres east of the site origin.
 * @param {number} y  Metres north of the site origin.
 * @returns {[number, number]}
 */
export function siteToLonLat(f, x, y) {
  const e = x + f.e0 - f.fe;
  const n = y + f.n0 - f.fn;
  const lat = n / f.radius / DEG;
  const lon = f.lonC + e / (f.radius * Math.cos(f.latTs * DEG)) / DEG;
  return [lon, lat];
}

/**
 * [lon, lat] degrees -> site metres [x, y].
 * @param {Frame} f
 * @param {number} lon  Degrees east.
 * @param {number} lat  Degrees (planetocentric).
 * @returns {[number, number]}
 */
export function lonLatToSite(f, lon, lat) {
  const e = f.radius * Math.cos(f.latTs * DEG) * (lon - f.lonC) * DEG + f.fe;
  const n = f.radius * lat * DEG + f.fn;
  return [e - f.e0, n - f.n0];
}
