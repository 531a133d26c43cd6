/**
 * @module zoom
 * Zoom percentage <-> view resolution.  100 % is one basemap pixel per screen pixel: the view
 * resolution (metres per screen pixel) equals the bottom image layer's full resolution
 * (`pyramid.json` `resolution`, metres per pixel at `max_zoom`).
 */

/**
 * @param {number} resolution      View resolution, metres per screen pixel.
 * @param {number} fullResolution  Basemap metres per pixel at full resolution.
 * @returns {number} Zoom in percent.
 */
export function percentFromResolution(resolution, fullResolution) {
  return (100 * fullResolution) / resolution;
}

/**
 * @param {number} percent         Zoom in percent (> 0).
 * @param {number} fullResolution  Basemap metres per pixel at full resolution.
 * @returns {number} View resolution, metres per screen pixel.
 */
export function resolutionFromPercent(percent, fullResolution) {
  return (100 * fullResolution) / percent;
}

/**
 * Parse what the user typed into the zoom readout: "150", "150%", " 12.5 % ", "0,5".
 * @param {string} text
 * @returns {number | null} A positive finite percentage, or null when the text is not one.
 */
export function parsePercent(text) {
  const t = text.trim().replace(/%$/, '').trim().replace(',', '.');
  if (!/^[0-9]*\.?[0-9]+(e[-+]?[0-9]+)?$/i.test(t)) {
    return null;
  }
  const v = Number(t);
  return Number.isFinite(v) && v > 0 ? v : null;
}

/**
 * Clamp a percentage to the range the view allows.
 * @param {number} percent
 * @param {number} minPercent
 * @param {number} maxPercent
 * @returns {number}
 */
export function clampPercent(percent, minPercent, maxPercent) {
  return Math.min(maxPercent, Math.max(minPercent, percent));
}
