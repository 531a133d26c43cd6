/**
 * @module traverse
 * The rover traverse on the map (paper II): the corrected path as a white line, a diamond at
 * each location with three or more Navcam stereo pairs (shown from 5 % zoom), and the selected
 * location.  The path's flat coordinates (one Float64Array, drawn by pathlayer.js straight
 * from the buffer) are shared with drag.js, which bends them in place.
 */
import Feature from 'ol/Feature.js';
import MultiPoint from 'ol/geom/MultiPoint.js';
import Point from 'ol/geom/Point.js';
import VectorLayer from 'ol/layer/Vector.js';
import VectorSource from 'ol/source/Vector.js';
import { Style, Stroke, Fill, RegularShape } from 'ol/style.js';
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
 * Diamonds per MultiPoint piece.  The pieces share one coordinate buffer (`subarray` views),
 * so the renderer's spatial index skips the pieces outside the view and a drag invalidates only
 * the pieces it moves.
 */
export const DIAMOND_PIECE = 32;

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
    // The line: drawn from `data.corrected` directly (pathlayer.js), re-read every frame.
    this.path = new PathLayer({ zIndex: TRAVERSE_Z,
      properties: { id: 'traverse', name: 'Traverse' } });
    this.lineLayer = this.path.layer;
    this.diamondSource = new VectorSource();
    /** @type {MultiPoint[]} The diamonds' pieces (views of {@link diamondFlat}). */
    this.diamondPieces = [];
    this.selectedGeom = new Point([0, 0]);
    /** @type {number} Selected location index or -1. */
    this.selected = -1;
    const common = { updateWhileInteracting: true, updateWhileAnimating: true };
    // Visible when resolution <= fullResolution * 100 / 5 (zoom >= 5 %); OL hides a layer at
    // resolution >= maxResolution, hence the hair of slack.
    this.diamondLayer = new VectorLayer({
      source: this.diamondSource,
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
    this.path.setPath(c, data.n);
    const nd = data.diamonds.length;
    this.diamondFlat = new Float64Array(2 * nd);
    this.diamondPieces = [];
    for (let i = 0; i < nd; i += DIAMOND_PIECE) {
      const g = new MultiPoint([]);
      g.setFlatCoordinates('XY', /** @type {any} */ (
        this.diamondFlat.subarray(2 * i, 2 * Math.min(nd, i + DIAMOND_PIECE))));
      this.diamondPieces.push(g);
    }
    // fill the coordinates before the features enter the source's spatial index
    for (let k = 0; k < nd; k++) {
      this.diamondFlat[2 * k] = c[2 * data.diamonds[k]];
      this.diamondFlat[2 * k + 1] = c[2 * data.diamonds[k] + 1];
    }
    this.diamondSource.clear(true);
    this.diamondSource.addFeatures(this.diamondPieces.map((g) => new Feature(g)));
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
    let k = a;
    for (; k < dia.length && dia[k] < hi; k++) {
      this.diamondFlat[2 * k] = pts[2 * dia[k]];
      this.diamondFlat[2 * k + 1] = pts[2 * dia[k] + 1];
    }
    if (k > a) {
      for (let j = Math.floor(a / DIAMOND_PIECE); j <= Math.floor((k - 1) / DIAMOND_PIECE); j++) {
        this.diamondPieces[j].changed();
      }
    }
    this.path.changed();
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
