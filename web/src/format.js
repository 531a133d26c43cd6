/**
 * @module format
 * Text for what the user sees: coordinates both ways (site metres and lon/lat), distances,
 * bearings, zoom percentages.  Pure functions.
 */

/**
 * Site metres, to the centimetre: "x 12.34 m, y -5.60 m".
 * @param {number} x
 * @param {number} y
 * @returns {string}
 */
export function formatSite(x, y) {
  return `x ${x.toFixed(2)} m, y ${y.toFixed(2)} m`;
}

/**
 * Planetocentric lon/lat in degrees with 7 decimals (about 6 mm on Mars), longitude east in
 * [0, 360): "lat -1.9462000°, lon 354.4734000° E".
 * @param {number} lon
 * @param {number} lat
 * @returns {string}
 */
export function formatLonLat(lon, lat) {
  return `lat ${lat.toFixed(7)}°, lon ${normLon(lon).toFixed(7)}° E`;
}

/**
 * Longitude east in [0, 360).
 * @param {number} lon
 * @returns {number}
 */
export function normLon(lon) {
  const l = ((lon % 360) + 360) % 360;
  return l >= 360 ? 0 : l;
}

/**
 * Both ways, site metres then lon/lat.
 * @param {number} x
 * @param {number} y
 * @param {[number, number]} lonlat
 * @returns {string}
 */
export function formatBoth(x, y, lonlat) {
  return `${formatSite(x, y)} | ${formatLonLat(lonlat[0], lonlat[1])}`;
}

/**
 * A distance in metres: "0.42 m", "123.45 m", "1.235 km".
 * @param {number} m
 * @returns {string}
 */
export function formatDistance(m) {
  if (Math.abs(m) >= 1000) {
    return `${(m / 1000).toFixed(3)} km`;
  }
  return `${m.toFixed(2)} m`;
}

/**
 * A bearing in degrees clockwise from north: "045.0°".
 * @param {number} deg  In [0, 360).
 * @returns {string}
 */
export function formatBearing(deg) {
  return `${deg.toFixed(1).padStart(5, '0')}°`;
}

/**
 * A zoom percentage with three significant figures at most, no trailing zeros:
 * 100 -> "100 %", 12.5 -> "12.5 %", 0.4567 -> "0.457 %", 1600 -> "1600 %".
 * @param {number} pct
 * @returns {string}
 */
export function formatPercent(pct) {
  let s;
  if (pct >= 100) {
    s = String(Math.round(pct));
  } else {
    s = String(Number(pct.toPrecision(3)));
  }
  return `${s} %`;
}
