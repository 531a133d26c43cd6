/**
 * @module api/client
 * The only module that talks to the server (docs/api.md).  Every function returns parsed
 * JSON or throws an {@link ApiError}; nothing else in web/src calls `fetch` or `EventSource`.
 */

/** An HTTP error from the API: `status` and the server's `{error, ...}` body. */
export class ApiError extends Error {
  /**
   * @param {number} status
   * @param {Object<string, any>} body
   */
  constructor(status, body) {
    super(body && body.error ? body.error : `HTTP ${status}`);
    this.name = 'ApiError';
    /** @type {number} */
    this.status = status;
    /** @type {Object<string, any>} */
    this.body = body || {};
  }

  /** True for 409: the edit was based on a stale version (or nothing to undo/redo). */
  get conflict() {
    return this.status === 409;
  }
}

/** @type {string} Prefix for every URL (empty: same origin). */
let base = '';

/**
 * Point the client at another origin (tests and debug pages).
 * @param {string} url  E.g. "http://127.0.0.1:8000"; no trailing slash.
 */
export function setBase(url) {
  base = url;
}

/**
 * @param {string} method
 * @param {string} path
 * @param {Object<string, any>} [body]
 * @param {AbortSignal} [signal]
 * @returns {Promise<any>}
 */
async function request(method, path, body, signal) {
  /** @type {RequestInit} */
  const init = { method, headers: {}, signal };
  if (body !== undefined) {
    init.body = JSON.stringify(body);
    /** @type {Object<string,string>} */ (init.headers)['Content-Type'] = 'application/json';
  }
  const resp = await fetch(base + path, init);
  let data = null;
  const text = await resp.text();
  if (text) {
    try {
      data = JSON.parse(text);
    } catch {
      data = { error: text };
    }
  }
  if (!resp.ok) {
    throw new ApiError(resp.status, data);
  }
  return data;
}

/** @returns {Promise<any>} `{name, frame, extent, version, traverse_version, mosaics_version}` */
export const getSite = () => request('GET', '/api/site');

/** @returns {Promise<any[]>} Layers, bottom first. */
export const getLayers = () => request('GET', '/api/layers');

/**
 * @param {string} id
 * @param {{visible?: boolean, opacity?: number, position?: number}} fields
 * @returns {Promise<any>} The layer.
 */
export const patchLayer = (id, fields) =>
  request('PATCH', `/api/layers/${encodeURIComponent(id)}`, fields);

/**
 * @param {number} x
 * @param {number} y
 * @returns {Promise<any>} `{x, y, lon, lat, pixels, elevation, navcam}`
 */
export const query = (x, y) => request('GET', `/api/query?x=${x}&y=${y}`);

/** @returns {Promise<any[]>} `[{name, kind, x, y, lon, lat, props}]` */
export const getPlaces = () => request('GET', '/api/places');

/** @returns {Promise<any>} `{version, n, reported, sol, site, drive, pairs, anchors, corrected}` */
export const getTraverse = () => request('GET', '/api/traverse');

/**
 * @param {number} idx
 * @returns {Promise<any>} The location's details.
 */
export const getLocation = (idx) => request('GET', `/api/locations/${idx}`);

/**
 * Move one location (a correction).
 * @param {number} point
 * @param {number} x
 * @param {number} y
 * @param {number} baseVersion
 * @returns {Promise<{version: number, event: any}>}
 */
export const postCorrection = (point, x, y, baseVersion) =>
  request('POST', '/api/corrections', { point, x, y, base_version: baseVersion });

/**
 * @param {number} point
 * @param {number} baseVersion
 * @returns {Promise<{version: number, event: any}>}
 */
export const resetCorrection = (point, baseVersion) =>
  request('POST', '/api/corrections/reset', { point, base_version: baseVersion });

/**
 * @param {number} baseVersion
 * @returns {Promise<{version: number, event: any}>}
 */
export const undo = (baseVersion) => request('POST', '/api/undo', { base_version: baseVersion });

/**
 * @param {number} baseVersion
 * @returns {Promise<{version: number, event: any}>}
 */
export const redo = (baseVersion) => request('POST', '/api/redo', { base_version: baseVersion });

/** @returns {Promise<any[]>} The correction log. */
export const getHistory = () => request('GET', '/api/history');

/** @returns {Promise<any[]>} `[{point, draw_order, info, tile_url}]` */
export const getMosaics = () => request('GET', '/api/mosaics');

/**
 * @param {number} point
 * @param {'front' | 'back'} where
 * @returns {Promise<any>}
 */
export const setMosaicOrder = (point, where) =>
  request('POST', `/api/mosaics/${point}/order`, { where });

/**
 * The overlay plan of map tile (z, x, y) of the overlay grid: the mosaic tiles to draw there,
 * bottom first (paper III.C).
 * @param {number} z
 * @param {number} x
 * @param {number} y
 * @param {AbortSignal} [signal]
 * @param {number} [without]  Plan as if this location had no mosaic (-1: the ordinary plan).
 * @returns {Promise<any>} `{z, x, y, bounds, resolution, grid, version, cached,
 *   tiles: [{point, layer, z, x, y, url}]}`
 */
export const getOverlay = (z, x, y, signal, without = -1) =>
  request('GET', `/api/overlay?z=${z}&x=${x}&y=${y}${without >= 0 ? `&without=${without}` : ''}`,
    undefined, signal);

/**
 * Full URL of a server path (tile images).
 * @param {string} path
 * @returns {string}
 */
export const url = (path) => base + path;

/**
 * URL of an export download.
 * @param {'kml' | 'geojson' | 'gpkg' | 'csv'} format
 * @param {boolean} [original=false]  The reported (uncorrected) path.
 * @returns {string}
 */
export function exportUrl(format, original = false) {
  return `${base}/api/export?format=${format}&original=${original ? 1 : 0}`;
}

/**
 * Subscribe to `GET /api/stream`; `onVersion` gets each `version` event's data
 * `{version, traverse_version, mosaics_version}`.
 * @param {(versions: {version: number, traverse_version?: number,
 *   mosaics_version?: number}) => void} onVersion
 * @param {(state: 'open' | 'error') => void} [onState]
 * @returns {EventSource}
 */
export function openStream(onVersion, onState) {
  const es = new EventSource(base + '/api/stream');
  es.addEventListener('version', (ev) => {
    try {
      const d = JSON.parse(/** @type {MessageEvent} */ (ev).data);
      onVersion(typeof d === 'number' ? { version: d } : d);
    } catch {
      /* ignore malformed events */
    }
  });
  if (onState) {
    es.addEventListener('open', () => onState('open'));
    es.addEventListener('error', () => onState('error'));
  }
  return es;
}
