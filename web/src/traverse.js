/**
 * @module traverse
 * The rover traverse on the map (paper II): the corrected path as a white line, a diamond at
 * each location with three or more Navcam stereo pairs (shown from 5 % zoom), and the selected
 * location.  The path's flat coordinates (one Float64Array, drawn as pieces that view it) are
 * shared with drag.js, which bends them in place.
 */
import Feature from 'ol/Feature.js';
import LineString from 'ol/geom/LineString.js';
import MultiPoint from 'ol/geom/MultiPoint.js';
import Point from 'ol/geom/Point.js';
import VectorLayer from 'ol/layer/Vector.js';
import VectorSource from 'ol/source/Vector.js';
import { Style, Stroke, Fill, RegularShape } from 'ol/style.js';
import { nearest } from './geometry.js';

/** Locations with at least this many stereo pairs get a diamond (paper II). */
export const MIN_PAIRS = 3;
/** Diamonds appear from this zoom percentage (paper II: >= 5 %). */
export const DIAMOND_MIN_PERCENT = 5;
/** z-index of the traverse layers: above every tile layer. */
export const TRAVERSE_Z = 2000;
/** Hit tolerance for clicking a diamond, CSS pixels. */
export const HIT_PX = 9;
/**
 * Points per line piece.  The path is drawn as pieces that share the one coordinate buffer
 * (`Float64Array.subarray` views, overlapping by one point), so that the renderer skips pieces
 * outside the view and a drag invalidates only the pieces it bends.
 */
export const PIECE = 256;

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

const diamondShape = (/** @type {string} */ fill, /** @type {number} */ r) =>
  new RegularShape({
    points: 4,
    radius: r,
    angle: 0,
    fill: new Fill({ color: fill }),
    stroke: new Stroke({ color: '#000', width: 1 }),
  });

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
    /** @type {LineString[]} The path's pieces (views of `data.corrected`). */
    this.pieces = [];
    // with its spatial index, so that only the pieces in view are drawn
    this.lineSource = new VectorSource();
    this.diamondGeom = new MultiPoint([]);
    this.selectedGeom = new Point([0, 0]);
    /** @type {number} Selected location index or -1. */
    this.selected = -1;
    const common = { updateWhileInteracting: true, updateWhileAnimating: true };
    this.lineLayer = new VectorLayer({
      source: this.lineSource,
      style: [
        new Style({ stroke: new Stroke({ color: 'rgba(0,0,0,0.55)', width: 4 }) }),
        new Style({ stroke: new Stroke({ color: '#ffffff', width: 2 }) }),
      ],
      zIndex: TRAVERSE_Z,
      properties: { id: 'traverse', name: 'Traverse' },
      ...common,
    });
    // Visible when resolution <= fullResolution * 100 / 5 (zoom >= 5 %); OL hides a layer at
    // resolution >= maxResolution, hence the hair of slack.
    this.diamondLayer = new VectorLayer({
      source: new VectorSource({ features: [new Feature(this.diamondGeom)] }),
      style: new Style({ image: diamondShape('#ffffff', 6) }),
      zIndex: TRAVERSE_Z + 1,
      maxResolution: ((fullResolution * 100) / DIAMOND_MIN_PERCENT) * (1 + 1e-9),
      properties: { id: 'diamonds', name: 'Navcam locations' },
      ...common,
    });
    this.selectedFeature = new Feature(this.selectedGeom);
    this.selectedLayer = new VectorLayer({
      source: new VectorSource({ features: [this.selectedFeature] }),
      style: new Style({ image: diamondShape('#ffeb3b', 9) }),
      zIndex: TRAVERSE_Z + 2,
      visible: false,
      ...common,
    });
    map.addLayer(this.lineLayer);
    map.addLayer(this.diamondLayer);
    map.addLayer(this.selectedLayer);
    /** @type {Float64Array} Diamond coordinates, flat. */
    this.diamondFlat = new Float64Array(0);
    /** @type {((lo: number, hi: number) => void)[]} Called after points [lo, hi) moved. */
    this.onRefresh = [];
  }

  /** True when diamonds are drawn at the current zoom. */
  diamondsVisible() {
    const r = this.map.getView().getResolution();
    return r !== undefined && r < /** @type {number} */ (this.diamondLayer.getMaxResolution());
  }

  /**
   * Show a new traverse state.
   * @param {TraverseData} data
   */
  setData(data) {
    this.data = data;
    const c = data.corrected;
    this.pieces = [];
    for (let i = 0; i < Math.max(1, data.n - 1); i += PIECE) {
      const end = Math.min(data.n, i + PIECE + 1);
      const g = new LineString([]);
      g.setFlatCoordinates('XY', /** @type {any} */ (c.subarray(2 * i, 2 * end)));
      this.pieces.push(g);
    }
    this.lineSource.clear(true);
    this.lineSource.addFeatures(this.pieces.map((g) => new Feature(g)));
    this.diamondFlat = new Float64Array(2 * data.diamonds.length);
    this.diamondGeom.setFlatCoordinates('XY', /** @type {any} */ (this.diamondFlat));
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
    const pts = d.corrected;
    const dia = d.diamonds;
    // first diamond >= lo (binary search), then copy while < hi
    let a = 0;
    let b = dia.length;
    while (a < b) {
      const m = (a + b) >> 1;
      if (dia[m] < lo) {
        a = m + 1;
      } else {
        b = m;
      }
    }
    for (let k = a; k < dia.length && dia[k] < hi; k++) {
      this.diamondFlat[2 * k] = pts[2 * dia[k]];
      this.diamondFlat[2 * k + 1] = pts[2 * dia[k] + 1];
    }
    // piece k holds points [k * PIECE, (k + 1) * PIECE]
    const k0 = Math.max(0, Math.floor((lo - 1) / PIECE));
    const k1 = Math.min(this.pieces.length - 1, Math.floor(Math.max(0, hi - 1) / PIECE));
    for (let k = k0; k <= k1; k++) {
      this.pieces[k].changed();
    }
    this.diamondGeom.changed();
    if (this.selected >= lo && this.selected < hi) {
      this.selectedGeom.setCoordinates(this.position(this.selected));
    }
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
    this.selectedLayer.setVisible(idx >= 0);
    if (idx >= 0) {
      this.selectedGeom.setCoordinates(this.position(idx));
    }
  }
}
