/**
 * @module tilegrid
 * Tile grid maths for a `pyramid.json` (docs/api.md).  Pure; layers.js turns the result into
 * an OpenLayers TileGrid.
 *
 * Level z (0 = coarsest, whole image in one tile) has resolution `resolution * 2**(Z - z)`
 * and `ceil(W / 2**(Z - z))` x `ceil(H / 2**(Z - z))` pixels; tile (x, y) covers columns
 * `x * tile_size ..` and rows `y * tile_size ..` of that level from the top-left corner
 * `(xmin, ymax)`.  Tile x counts columns from the west, y rows from the north.
 */

/**
 * @typedef {Object} PyramidInfo  The parts of pyramid.json used here.
 * @property {number} tile_size
 * @property {number} width
 * @property {number} height
 * @property {number} max_zoom
 * @property {number} resolution  Metres per pixel at z = max_zoom.
 * @property {number[]} extent    [xmin, ymin, xmax, ymax] (mosaics: relative to the location).
 */

/**
 * Resolutions of levels z = 0..max_zoom, coarsest first.
 * @param {PyramidInfo} info
 * @returns {number[]}
 */
export function resolutions(info) {
  const out = [];
  for (let z = 0; z <= info.max_zoom; z++) {
    out.push(info.resolution * 2 ** (info.max_zoom - z));
  }
  return out;
}

/**
 * Number of tile columns and rows at level z.
 * @param {PyramidInfo} info
 * @param {number} z
 * @returns {{cols: number, rows: number}}
 */
export function tileCounts(info, z) {
  const f = 2 ** (info.max_zoom - z);
  const w = Math.ceil(info.width / f);
  const h = Math.ceil(info.height / f);
  return { cols: Math.ceil(w / info.tile_size), rows: Math.ceil(h / info.tile_size) };
}

/**
 * The extent in metres of tile (z, x, y), offset by (dx, dy) (a mosaic's location).
 * @param {PyramidInfo} info
 * @param {number} z
 * @param {number} x
 * @param {number} y
 * @param {number} [dx=0]
 * @param {number} [dy=0]
 * @returns {number[]} [xmin, ymin, xmax, ymax]
 */
export function tileExtent(info, z, x, y, dx = 0, dy = 0) {
  const span = info.tile_size * info.resolution * 2 ** (info.max_zoom - z);
  const x0 = info.extent[0] + dx + x * span;
  const y1 = info.extent[3] + dy - y * span;
  return [x0, y1 - span, x0 + span, y1];
}

/**
 * Options for an OpenLayers `TileGrid`: origin top-left, resolutions, tile size, extent; the
 * whole pyramid shifted by (dx, dy) metres (mosaics are stored relative to their location).
 * @param {PyramidInfo} info
 * @param {number} [dx=0]
 * @param {number} [dy=0]
 * @returns {{origin: number[], resolutions: number[], tileSize: number, extent: number[]}}
 */
export function gridOptions(info, dx = 0, dy = 0) {
  const e = info.extent;
  return {
    origin: [e[0] + dx, e[3] + dy],
    resolutions: resolutions(info),
    tileSize: info.tile_size,
    extent: [e[0] + dx, e[1] + dy, e[2] + dx, e[3] + dy],
  };
}

/**
 * The build of a pyramid stored before build ids (`rovermap.layers.LEGACY_BUILD`).
 * @type {string}
 */
export const LEGACY_BUILD = '0';

/**
 * The tile URL template of one build of a layer, the same as the server's
 * `rovermap.layers.tile_url(layer_id, build, ext)`: `/tiles/{layer}/{build}/{z}/{x}/{y}.{ext}`
 * with the placeholders kept.  A rebuilt layer has a new build, so new URLs: its tiles can be
 * cached forever (`immutable`) and are never stale.
 * @param {string} layerId
 * @param {string} build
 * @param {string} ext  Tile file extension (`webp`, `jpg`, `png`).
 * @returns {string}
 */
export function tileTemplate(layerId, build, ext) {
  return `/tiles/${layerId}/${build}/{z}/{x}/{y}.${ext}`;
}

/**
 * The tile URL template of a `/api/layers` or `/api/mosaics` entry, built from its id (or
 * `layer_id`) and its `info.build` / `info.ext` (equal to the entry's `tile_url`).
 * @param {{id?: string, layer_id?: string, info: {build?: string, ext?: string}}} entry
 * @returns {string}
 */
export function entryTemplate(entry) {
  const id = entry.layer_id ?? entry.id ?? '';
  return tileTemplate(id, entry.info.build || LEGACY_BUILD, entry.info.ext || 'webp');
}

/**
 * Fill a `{z}/{x}/{y}` URL template.
 * @param {string} template  E.g. "/tiles/base/b1a2b3c4d5e6/{z}/{x}/{y}.webp".
 * @param {number} z
 * @param {number} x
 * @param {number} y
 * @returns {string}
 */
export function tileUrl(template, z, x, y) {
  return template.replace('{z}', String(z)).replace('{x}', String(x)).replace('{y}', String(y));
}
