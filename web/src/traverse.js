/**
 * @module traverse
 * The rover traverse on the map (paper II): the corrected path as a white line, a diamond at
 * each location (shown from 5 % zoom, thinned by screen distance), the selected location, and
 * the imported reference path (the science team's own solution) as a layer of its own.
 * Locations are the server's `locations` (`GET /api/traverse`: every drive end without
 * stereo-pairs information, else the paper's 3+ pairs rule; src/rovermap/traverse/locations.py);
 * older servers without the field: 3+ pairs.  The path's flat coordinates (one Float64Array, drawn by pathlayer.js straight
 * from the buffer) are shared with drag.js, which bends them in place.
 */
import { nearest } from './geometry.js';
import { PathLayer } from './pathlayer.js';

/** The reference path's look: a dashed cyan line on a dark halo (distinct from the white
 * corrected path). */
export const REFERENCE_STYLE = Object.freeze([
  Object.freeze({ color: 'rgba(0,0,0,0.5)', width: 4 }),
  Object.freeze({ color: '#00e5ff', width: 2, dash: [6, 4] }),
]);

/** Locations with at least this many stereo pairs get a diamond (paper II). */
export const MIN_PAIRS = 3;
/** Diamonds appear from this zoom percentage (paper II: >= 5 %). */
export const DIAMOND_MIN_PERCENT = 5;
/** z-index of the traverse layers: above every tile layer. */
export const TRAVERSE_Z = 2000;
/** Hit tolerance for clicking a diamond, CSS pixels. */
export const HIT_PX = 9;

/**
 * @typedef {Object} TraverseData  `GET /api/traverse`, with typed arrays.
 * @property {number} version
 * @property {number} n
 * @property {Float64Array} reported   Flat [x0, y0, x1, y1, ...].
 * @property {Float64Array} corrected  Flat; the line geometry's own coordinates.
 * @property {number[]} sol
 * @property {number[]} site
 * @property {number[]} drive
 * @property {number[]} pairs
 * @property {Map<number, number[]>} anchors  Corrected location -> [x, y].
 * @property {Int32Array} diamonds     Indices of the locations (sorted).
 * @property {Float64Array | null} reference  The reference path's finite points, flat.
 * @property {number} referenceN         Its number of points.
 * @property {Map<number, number>} rotations  Location -> degrees clockwise its mosaic is drawn
 *   turned by about it (`mosaic_rotations`: a correction with a heading; mosaics.js).
 */

/**
 * Convert the JSON of `GET /api/traverse`.
 * @param {import('./api/types.js').TraverseJson} t
 * @returns {TraverseData}
 */
export function fromJson(t) {
  /** @type {number[]} */
  let diamonds = [];
  if (Array.isArray(t.locations)) {
    diamonds = t.locations.map(Number).filter((/** @type {number} */ i) => i >= 0 && i < t.n);
    diamonds.sort((a, b) => a - b);
  } else {
    for (let i = 0; i < t.n; i++) {
      if (t.pairs[i] >= MIN_PAIRS) {
        diamonds.push(i);
      }
    }
  }
  /** @type {number[]} */
  const ref = [];
  if (Array.isArray(t.reference)) {
    for (let i = 0; 2 * i + 1 < t.reference.length; i++) {
      const x = t.reference[2 * i];
      const y = t.reference[2 * i + 1];
      if (typeof x === 'number' && typeof y === 'number' && Number.isFinite(x + y)) {
        ref.push(x, y);
      }
    }
  }
  /** @type {Map<number, number[]>} */
  const anchors = new Map();
  for (const [k, v] of Object.entries(t.anchors || {})) {
    anchors.set(Number(k), [Number(v[0]), Number(v[1])]);
  }
  /** @type {Map<number, number>} */
  const rotations = new Map();
  for (const [k, v] of Object.entries(t.mosaic_rotations || {})) {
    if (Number.isFinite(Number(v)) && Number(v) !== 0) {
      rotations.set(Number(k), Number(v));
    }
  }
  return {
    version: t.version,
    n: t.n,
    reported: Float64Array.from(t.reported),
    corrected: Float64Array.from(t.corrected),
    sol: t.sol,
    site: t.site,
    drive: t.drive,
    pairs: t.pairs,
    anchors,
    diamonds: Int32Array.from(diamonds),
    reference: ref.length ? Float64Array.from(ref) : null,
    referenceN: ref.length / 2,
    rotations,
  };
}

/** The traverse layers and their data. */
export class TraverseView {
  /**
   * @param {import('ol/Map.js').default} map
   * @param {number} fullResolution  Metres per pixel at 100 %.
   */
  constructor(map, fullResolution) {
    this.map = map;
    /** @type {TraverseData | null} */
    this.data = null;
    // Line, diamonds and the selected diamond: drawn from `data.corrected` directly, re-read
    // every frame (pathlayer.js).  Diamonds show when resolution < fullResolution * 100 / 5
    // (zoom >= 5 %), with a hair of slack for the float division.
    this.path = new PathLayer({ zIndex: TRAVERSE_Z,
      properties: { id: 'traverse', name: 'Traverse', overlay: true },
      diamondMaxResolution: ((fullResolution * 100) / DIAMOND_MIN_PERCENT) * (1 + 1e-9) });
    this.lineLayer = this.path.layer;
    // the locations (diamonds) as a row of their own in the layers panel
    const path = this.path;
    this.lineLayer.set('sublayers', [{ id: 'locations', name: 'Locations', layer: {
      getVisible: () => path.showDiamonds,
      setVisible: (/** @type {boolean} */ v) => { path.showDiamonds = v; path.changed(); },
      getOpacity: () => path.diamondOpacity,
      setOpacity: (/** @type {number} */ v) => { path.diamondOpacity = v; path.changed(); },
    } }]);
    // the imported reference path, below the traverse, hidden until there is one
    this.referencePath = new PathLayer({ zIndex: TRAVERSE_Z - 1,
      properties: { id: 'reference', name: 'Reference path (imported)', overlay: true,
        empty: true },
      lineStyles: REFERENCE_STYLE });
    this.referenceLayer = this.referencePath.layer;
    this.referenceLayer.setVisible(false);
    map.addLayer(this.referenceLayer);
    /** @type {number} Selected location index or -1. */
    this.selected = -1;
    map.addLayer(this.lineLayer);
    /** @type {((lo: number, hi: number) => void)[]} Called after points [lo, hi) moved. */
    this.onRefresh = [];
  }

  /** True when diamonds are drawn at the current zoom. */
  diamondsVisible() {
    const r = this.map.getView().getResolution();
    return this.path.showDiamonds && r !== undefined && r < this.path.diamondMaxResolution;
  }

  /**
   * Show a new traverse state.
   * @param {TraverseData} data
   */
  setData(data) {
    const first = this.data === null;
    this.data = data;
    this.path.setPath(data.corrected, data.n, data.diamonds, Array.from(data.anchors.keys()));
    const ref = data.reference;
    this.referencePath.setPath(ref ?? new Float64Array(0), ref ? data.referenceN : 0);
    this.referenceLayer.set('empty', !ref);
    if (first && ref) {
      this.referenceLayer.setVisible(true);
    }
    this.refresh(0, data.n);
    if (this.selected >= data.n) {
      this.select(-1);
    }
  }

  /**
   * Redraw after the path's points [lo, hi) changed in place.
   * @param {number} lo
   * @param {number} hi
   */
  refresh(lo, hi) {
    const d = this.data;
    if (!d) {
      return;
    }
    this.path.changed();
    for (const f of this.onRefresh) {
      f(lo, hi);
    }
  }

  /**
   * Current (corrected) position of a location.
   * @param {number} idx
   * @returns {number[]}
   */
  position(idx) {
    const c = /** @type {TraverseData} */ (this.data).corrected;
    return [c[2 * idx], c[2 * idx + 1]];
  }

  /**
   * The diamond under a map coordinate, or -1.  Only when diamonds are visible.
   * @param {number[]} coordinate
   * @returns {number} A location index or -1.
   */
  hit(coordinate) {
    const d = this.data;
    const res = this.map.getView().getResolution();
    if (!d || !res || !this.diamondsVisible()) {
      return -1;
    }
    // the diamonds drawn (thinned) and the selected one: what the user can see and click
    const shown = this.path.shownDiamonds(res);
    const k = nearest(d.corrected, shown, coordinate[0], coordinate[1], HIT_PX * res);
    if (this.selected >= 0) {
      const s = nearest(d.corrected, [this.selected], coordinate[0], coordinate[1], HIT_PX * res);
      if (s === 0) {
        return this.selected;
      }
    }
    return k < 0 ? -1 : shown[k];
  }

  /**
   * Select a location (-1: none).
   * @param {number} idx
   */
  select(idx) {
    this.selected = idx;
    this.path.select(idx);
  }
}
