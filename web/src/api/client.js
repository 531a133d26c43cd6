/**
 * @module api/client
 * The only module that talks to the server (docs/api.md).  Every function returns parsed
 * JSON or throws an {@link ApiError}; nothing else in web/src calls `fetch` or `EventSource`.
 *
 * Writes are sent as `Content-Type: application/json` from the page's own origin (the server
 * refuses anything else).  A 401 (a team server: not logged in, or the session ended) opens the
 * login form ({@link module:login}) before the error is thrown.
 */
import { showLogin } from '../login.js';

/** @typedef {import('./types.js').Site} Site */
/** @typedef {import('./types.js').LayerEntry} LayerEntry */
/** @typedef {import('./types.js').QueryAnswer} QueryAnswer */
/** @typedef {import('./types.js').PlaceJson} PlaceJson */
/** @typedef {import('./types.js').TraverseJson} TraverseJson */
/** @typedef {import('./types.js').LocationDetails} LocationDetails */
/** @typedef {import('./types.js').CorrectionEvent} CorrectionEvent */
/** @typedef {import('./types.js').EditResult} EditResult */
/** @typedef {import('./types.js').StreamVersions} StreamVersions */
/** @typedef {import('./types.js').MosaicEntry} MosaicEntry */
/** @typedef {import('./types.js').OverlayPlan} OverlayPlan */

/**
 * @typedef {Object<string, unknown> & {error?: string}} ErrorBody  An error answer's JSON
 *   (`{error, ...}`; a 409 also has `current_version`).
 */

/** An HTTP error from the API: `status` and the server's `{error, ...}` body. */
export class ApiError extends Error {
  /**
   * @param {number} status
   * @param {ErrorBody | null} body
   */
  constructor(status, body) {
    super(body && body.error ? String(body.error) : `HTTP ${status}`);
    this.name = 'ApiError';
    /** @type {number} */
    this.status = status;
    /** @type {ErrorBody} */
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
 * One API request.  `T` is the shape of the answer (api/types.js), named by the caller (the
 * server's JSON is not checked here).
 * @template [T=unknown]
 * @param {string} method
 * @param {string} path
 * @param {unknown} [body]  Sent as JSON.
 * @param {AbortSignal} [signal]
 * @returns {Promise<T>}
 */
export async function request(method, path, body, signal) {
  /** @type {RequestInit} */
  const init = { method, headers: {}, signal };
  if (body !== undefined) {
    init.body = JSON.stringify(body);
    /** @type {Object<string,string>} */ (init.headers)['Content-Type'] = 'application/json';
  }
  const resp = await fetch(base + path, init);
  if (resp.status === 401 && path !== '/api/login') {
    showLogin();
  }
  /** @type {unknown} */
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
    throw new ApiError(resp.status, typeof data === 'object' && data !== null
      ? /** @type {ErrorBody} */ (data) : { error: String(data ?? `HTTP ${resp.status}`) });
  }
  return /** @type {T} */ (data);
}

/**
 * Log in to a team server; the session cookie is set by the response (HttpOnly).
 * @param {string} name
 * @param {string} password
 * @returns {Promise<{name: string, role: string}>}
 */
export const login = (name, password) => request('POST', '/api/login', { name, password });

/** @returns {Promise<{ok: boolean}>} End this session. */
export const logout = () => request('POST', '/api/logout', {});

/**
 * Who this page acts as: `name` null when not logged in; `accounts` false on a one-person
 * server (no login needed).
 * @returns {Promise<{name: string | null, role: string | null, accounts: boolean}>}
 */
export const me = () => request('GET', '/api/me');

/** @returns {Promise<Site>} `{name, frame, extent, version, traverse_version, mosaics_version}` */
export const getSite = () => request('GET', '/api/site');

/** @returns {Promise<LayerEntry[]>} Layers, top first (highest position first). */
export const getLayers = () => request('GET', '/api/layers');

/**
 * @param {string} id
 * @param {{visible?: boolean, opacity?: number, position?: number}} fields
 * @returns {Promise<LayerEntry>} The layer.
 */
export const patchLayer = (id, fields) =>
  request('PATCH', `/api/layers/${encodeURIComponent(id)}`, fields);

/**
 * @param {number} x
 * @param {number} y
 * @returns {Promise<QueryAnswer>} `{x, y, lon, lat, pixels, elevation, navcam}`
 */
export const query = (x, y) => request('GET', `/api/query?x=${x}&y=${y}`);

/**
 * The elevation profile along a polyline of site points (docs/api.md `GET /api/profile`).
 * @param {number[][]} line  `[[x, y], ...]`, at least two points.
 * @param {number} n  Samples.
 * @param {AbortSignal} [signal]
 * @returns {Promise<import('../tools/profile.js').ProfileDoc>}
 */
export const getProfile = (line, n, signal) =>
  request('GET', `/api/profile?line=${line.flat().join(',')}&n=${n}`, undefined, signal);

/** @returns {Promise<PlaceJson[]>} `[{name, kind, x, y, lon, lat, props}]` */
export const getPlaces = () => request('GET', '/api/places');

/** @returns {Promise<TraverseJson>} `{version, n, reported, corrected, ..., mosaic_rotations}` */
export const getTraverse = () => request('GET', '/api/traverse');

/**
 * @param {number} idx
 * @returns {Promise<LocationDetails>} The location's details.
 */
export const getLocation = (idx) => request('GET', `/api/locations/${idx}`);

/**
 * Move one location (a correction).
 * @param {number} point
 * @param {number} x
 * @param {number} y
 * @param {number} baseVersion
 * @returns {Promise<EditResult>}
 */
export const postCorrection = (point, x, y, baseVersion) =>
  request('POST', '/api/corrections', { point, x, y, base_version: baseVersion });

/**
 * @param {number} point
 * @param {number} baseVersion
 * @returns {Promise<EditResult>}
 */
export const resetCorrection = (point, baseVersion) =>
  request('POST', '/api/corrections/reset', { point, base_version: baseVersion });

/**
 * @param {number} baseVersion
 * @returns {Promise<EditResult>}
 */
export const undo = (baseVersion) => request('POST', '/api/undo', { base_version: baseVersion });

/**
 * @param {number} baseVersion
 * @returns {Promise<EditResult>}
 */
export const redo = (baseVersion) => request('POST', '/api/redo', { base_version: baseVersion });

/** @returns {Promise<CorrectionEvent[]>} The correction log. */
export const getHistory = () => request('GET', '/api/history');

/** @returns {Promise<MosaicEntry[]>} `[{point, draw_order, info, tile_url}]` */
export const getMosaics = () => request('GET', '/api/mosaics');

/**
 * @param {number} point
 * @param {'front' | 'back'} where
 * @returns {Promise<{ok: boolean} & StreamVersions>}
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
 * @returns {Promise<OverlayPlan>} `{z, x, y, bounds, resolution, grid, version, cached,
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
 * A tile image (mosaics), fetched and decoded off the main thread (`createImageBitmap`): a
 * decoded bitmap costs no decode in the frame that first draws it.
 * @param {string} path  Server path of the image, e.g. "/tiles/mosaic-135/2/0/2.webp".
 * @param {AbortSignal} [signal]
 * @returns {Promise<ImageBitmap>}  Rejects with an {@link ApiError} for an HTTP error.
 */
export async function getImage(path, signal) {
  const resp = await fetch(base + path, { signal });
  if (resp.status === 401) {
    showLogin();
  }
  if (!resp.ok) {
    throw new ApiError(resp.status, { error: `HTTP ${resp.status} ${path}` });
  }
  return createImageBitmap(await resp.blob());
}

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
 * Subscribe to `GET /api/stream`; `onVersion` gets the data of each `version` event
 * `{version, traverse_version, mosaics_version, layers_version}` and of each `correction` event
 * (the same counters plus `event`, one log entry).  Every event has an `id`, so the browser's
 * automatic reconnect (`Last-Event-ID`) gets exactly the events it missed.
 * @param {(versions: StreamVersions) => void} onVersion
 * @param {(state: 'open' | 'error') => void} [onState]
 * @returns {EventSource}
 */
export function openStream(onVersion, onState) {
  const es = new EventSource(base + '/api/stream');
  /** @param {Event} ev */
  const listener = (ev) => {
    try {
      const d = JSON.parse(/** @type {MessageEvent} */ (ev).data);
      onVersion(typeof d === 'number' ? { version: d } : d);
    } catch {
      /* ignore malformed events */
    }
  };
  es.addEventListener('version', listener);
  es.addEventListener('correction', listener);
  es.addEventListener('error', () => {
    if (es.readyState === EventSource.CLOSED) {
      // A non-200 answer (401: logged out) closes the stream for good; ask who we are.
      me().catch(() => {});
    }
  });
  if (onState) {
    es.addEventListener('open', () => onState('open'));
    es.addEventListener('error', () => onState('error'));
  }
  return es;
}
