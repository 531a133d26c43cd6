/**
 * @module geometry
 * Geometry for the ruler, the scale bar, the query tool and hit tests: plane geometry in site
 * metres (x east, y north), thinning for legibility, and ground distances on the body's sphere
 * (every metre figure the user reads is a ground distance, issue 10 item 3).  Pure.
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

/**
 * Thin points for legibility: at most one per square cell of side `cell` map units (cells
 * counted from the map origin, so a pan keeps the same choice and only a zoom changes it).
 * Points listed in `first` (the selected location, the corrected ones) claim their cells
 * before the rest; the rest go in index order.  O(n).
 * @param {ArrayLike<number>} flat  Interleaved [x0, y0, x1, y1, ...].
 * @param {ArrayLike<number>} idx   Point indices to thin.
 * @param {number} cell             Cell side, map units (> 0; Infinity or NaN: keep all).
 * @param {ArrayLike<number>} [first]  Point indices placed first (kept if in `idx`).
 * @returns {Int32Array} The kept indices, sorted.
 */
export function thinByCell(flat, idx, cell, first = []) {
  if (!(cell > 0) || !Number.isFinite(cell) || idx.length < 2) {
    return Int32Array.from(idx);
  }
  /** @type {Set<number>} */
  const taken = new Set();
  /** @type {Set<number>} */
  const wanted = new Set();
  for (let k = 0; k < idx.length; k++) {
    wanted.add(idx[k]);
  }
  /** @type {number[]} */
  const out = [];
  /** @type {Set<number>} */
  const kept = new Set();
  const OFF = 1 << 20;
  const claim = (/** @type {number} */ i) => {
    const kx = Math.floor(flat[2 * i] / cell) + OFF;
    const ky = Math.floor(flat[2 * i + 1] / cell) + OFF;
    const key = kx * 2097152 + ky;
    if (!Number.isFinite(key) || taken.has(key) || kept.has(i)) {
      return;
    }
    taken.add(key);
    kept.add(i);
    out.push(i);
  };
  for (let k = 0; k < first.length; k++) {
    if (wanted.has(first[k])) {
      claim(first[k]);
    }
  }
  for (let k = 0; k < idx.length; k++) {
    claim(idx[k]);
  }
  return Int32Array.from(out).sort();
}

const RAD = Math.PI / 180;

/**
 * Ground distance on a sphere of radius `radius` between two lon/lat points (degrees): the
 * haversine formula, the same great circle as pyproj's `Geod(a=R, b=R)` on the server, good
 * to rounding at every latitude and distance.
 * @param {number} lon1
 * @param {number} lat1
 * @param {number} lon2
 * @param {number} lat2
 * @param {number} radius  Metres (the body's, from `GET /api/site` `frame.eqc.radius_m`).
 * @returns {number} Metres.
 */
export function haversine(lon1, lat1, lon2, lat2, radius) {
  const p1 = lat1 * RAD;
  const p2 = lat2 * RAD;
  const s1 = Math.sin((p2 - p1) / 2);
  const s2 = Math.sin(((lon2 - lon1) * RAD) / 2);
  const h = s1 * s1 + Math.cos(p1) * Math.cos(p2) * s2 * s2;
  return 2 * radius * Math.asin(Math.min(1, Math.sqrt(h)));
}

/**
 * Initial bearing of the great circle from point 1 to point 2, degrees clockwise from true
 * north in [0, 360).
 * @param {number} lon1
 * @param {number} lat1
 * @param {number} lon2
 * @param {number} lat2
 * @returns {number}
 */
export function geoBearing(lon1, lat1, lon2, lat2) {
  const p1 = lat1 * RAD;
  const p2 = lat2 * RAD;
  const dl = (lon2 - lon1) * RAD;
  const y = Math.sin(dl) * Math.cos(p2);
  const x = Math.cos(p1) * Math.sin(p2) - Math.sin(p1) * Math.cos(p2) * Math.cos(dl);
  const d = ((Math.atan2(y, x) / RAD) + 360) % 360;
  return d === 360 ? 0 : d;
}

/**
 * Ground metres per map unit (site metre) along x (east) and y (north) at latitude `lat` for
 * the site's equirectangular projection (E = R cos(lat_ts) lon, N = R lat): cos(lat) /
 * cos(lat_ts) east, 1 north.  What the scale bar shows (horizontal, so east).
 * @param {number} lat    Degrees.
 * @param {number} latTs  The projection's latitude of true scale, degrees.
 * @returns {[number, number]}
 */
export function groundPerUnit(lat, latTs) {
  return [Math.cos(lat * RAD) / Math.cos(latTs * RAD), 1];
}
