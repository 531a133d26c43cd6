/**
 * @module scalebar
 * The scale bar reads ground metres (issue 10 item 3): the site's map units are projected
 * metres of an equirectangular projection, ground metres only on its standard parallel, so the
 * 'site' projection is told its point resolution, ground metres per pixel along x at the
 * point's latitude ({@link groundPerUnit}: cos(lat) / cos(lat_ts)).  OpenLayers' ScaleLine
 * asks the projection, so the bar is true wherever the view is (Gusev in a lat_ts = 0 frame
 * read 3.3 % long before).
 */
import { siteToLonLat } from './coords.js';
import { groundPerUnit } from './geometry.js';

/**
 * Ground metres per pixel at a site-metre coordinate.
 * @param {import('./coords.js').Frame} frame
 * @param {number} resolution  Map units (site metres) per pixel.
 * @param {ArrayLike<number>} coord  [x, y] site metres.
 * @returns {number}
 */
export function groundResolution(frame, resolution, coord) {
  const [, lat] = siteToLonLat(frame, coord[0], coord[1]);
  return resolution * groundPerUnit(lat, frame.latTs)[0];
}

/**
 * Make `projection` report ground resolutions (what the scale bar shows).
 * @param {import('ol/proj/Projection.js').default} projection
 * @param {import('./coords.js').Frame} frame
 */
export function useGroundScale(projection, frame) {
  projection.setGetPointResolution((resolution, coord) =>
    groundResolution(frame, resolution, coord));
}
