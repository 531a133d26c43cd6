/**
 * @module traverse
 * The rover traverse on the map (paper II): the corrected path as a white line, a diamond at
 * each location with three or more Navcam stereo pairs (shown from 5 % zoom), and the selected
 * location.  The path's flat coordinates (one Float64Array, drawn by pathlayer.js straight
 * from the buffer) are shared with drag.js, which bends them in place.
 */
import { nearest } from './geometry.js';
import { PathLayer } from './pathlayer.js';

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
 * @property {Int32Array} diamonds     Indices of the locations with >= MIN_PAIRS pairs.
 */

/**
 * Convert the JSON of `GET /api/traverse`.
 * @param {any} t
 * @returns {TraverseData}
 */
export function fromJson(t) {
  const diamonds = [];
  for (let i = 0; i < t.n; i++) {
    if (t.pairs[i] >= MIN_PAIRS) {
      diamonds.push(i);
    }
  }
  const anchors = new Map();
  for (const [k, v] of Object.entries(t.anchors || {})) {
    anchors.set(Number(k), [Number(v[0]), Number(v[1])]);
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
      properties: { id: 'traverse', name: 'Traverse' },
      diamondMaxResolution: ((fullResolution * 100) / DIAMOND_MIN_PERCENT) * (1 + 1e-9) });
    this.lineLayer = this.path.layer;
    /** @type {number} Selected location index or -1. */
    this.selected = -1;
    map.addLayer(this.lineLayer);
    /** @type {((lo: number, hi: number) => void)[]} Called after points [lo, hi) moved. */
    this.onRefresh = [];
  }

  /** True when diamonds are drawn at the current zoom. */
  diamondsVisible() {
    const r = this.map.getView().getResolution();
    return r !== undefined && r < this.path.diamondMaxResolution;
  }

  /**
   * Show a new traverse state.
   * @param {TraverseData} data
   */
  setData(data) {
    this.data = data;
    this.path.setPath(data.corrected, data.n, data.diamonds);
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
    const k = nearest(d.corrected, d.diamonds, coordinate[0], coordinate[1], HIT_PX * res);
    return k < 0 ? -1 : d.diamonds[k];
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
