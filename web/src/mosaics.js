/**
 * @module mosaics
 * Navcam mosaics on the map (paper II, issue 4): from 50 % zoom each location's mosaic pyramid
 * (`GET /api/mosaics`; its extent is relative to the location) is drawn centred on the
 * location's current corrected position.  Mosaics move live while the path is dragged; the
 * dragged location's mosaic is half transparent so the basemap shows through; "Show only this
 * mosaic" (details panel) hides the others.
 *
 * A mosaic moves without reloading its tiles: its tile grid ({@link MovableTileGrid}) shifts
 * its origin and extent, and OpenLayers places the cached tiles at the new place.
 */
import TileLayer from 'ol/layer/Tile.js';
import XYZ from 'ol/source/XYZ.js';
import TileGrid from 'ol/tilegrid/TileGrid.js';
import { gridOptions } from './tilegrid.js';
import { crispWhenMagnified } from './layers.js';
import * as api from './api/client.js';

/** Mosaics appear from this zoom percentage (paper II: 50 %). */
export const MOSAIC_MIN_PERCENT = 50;
/** Opacity of the mosaic being dragged (paper II: "partially transparent during the drag"). */
export const DRAG_OPACITY = 0.5;
/** z-index base of the mosaics: above the tile layers, below the traverse. */
export const MOSAICS_Z = 1000;

/** A tile grid that can be shifted by (dx, dy) metres after construction. */
export class MovableTileGrid extends TileGrid {
  /** @param {import('ol/tilegrid/TileGrid.js').Options} options */
  constructor(options) {
    super(options);
    /** @type {number[]} */
    this.shift = [0, 0];
  }

  /**
   * @param {number} dx
   * @param {number} dy
   * @returns {boolean} True when the shift changed.
   */
  setShift(dx, dy) {
    if (this.shift[0] === dx && this.shift[1] === dy) {
      return false;
    }
    this.shift = [dx, dy];
    return true;
  }

  /**
   * @param {number} z
   * @returns {import('ol/coordinate.js').Coordinate}
   */
  getOrigin(z) {
    const o = super.getOrigin(z);
    const sh = this.shift; // undefined while TileGrid's constructor runs
    return sh ? [o[0] + sh[0], o[1] + sh[1]] : o;
  }

  /** @returns {import('ol/extent.js').Extent} */
  getExtent() {
    const e = super.getExtent();
    if (!this.shift || !e) {
      return e;
    }
    const [dx, dy] = this.shift;
    return [e[0] + dx, e[1] + dy, e[2] + dx, e[3] + dy];
  }
}

/** The mosaic layers. */
export class MosaicOverlay {
  /**
   * @param {import('ol/Map.js').default} map
   * @param {import('./traverse.js').TraverseView} tview
   * @param {import('./details.js').DetailsPanel} details
   * @param {number} fullResolution  Metres per pixel at 100 %.
   * @param {import('ol/proj/Projection.js').default} projection
   * @param {import('./loading.js').LoadingIndicator} loading
   */
  constructor(map, tview, details, fullResolution, projection, loading) {
    this.map = map;
    this.tview = tview;
    this.details = details;
    this.fullResolution = fullResolution;
    this.projection = projection;
    this.loading = loading;
    /** @type {Map<number, {layer: TileLayer<XYZ>, grid: MovableTileGrid, entry: any}>} */
    this.byPoint = new Map();
    /** @type {number} Location being dragged, or -1. */
    this.dragged = -1;
    tview.onRefresh.push((lo, hi) => this.follow(lo, hi));
  }

  /** Fetch the mosaic list and build a layer per mosaic. */
  async load() {
    const list = await api.getMosaics();
    for (const { layer } of this.byPoint.values()) {
      this.map.removeLayer(layer);
    }
    this.byPoint.clear();
    const maxRes = ((this.fullResolution * 100) / MOSAIC_MIN_PERCENT) * (1 + 1e-9);
    for (const m of list) {
      const grid = new MovableTileGrid(gridOptions(m.info));
      const source = new XYZ({ url: m.tile_url, projection: this.projection, tileGrid: grid,
        transition: 0, wrapX: false });
      const layer = new TileLayer({
        source, zIndex: MOSAICS_Z + m.draw_order, maxResolution: maxRes,
        properties: { id: `mosaic-${m.point}`, kind: 'mosaic', point: m.point },
      });
      crispWhenMagnified(layer, m.info.resolution);
      this.loading.watch(source);
      this.map.addLayer(layer);
      this.byPoint.set(m.point, { layer, grid, entry: m });
    }
    this.update();
  }

  /**
   * Move the mosaics of locations [lo, hi) to their current positions.
   * @param {number} lo
   * @param {number} hi
   */
  follow(lo, hi) {
    const d = this.tview.data;
    if (!d) {
      return;
    }
    for (const [point, m] of this.byPoint) {
      if (point >= lo && point < hi && point < d.n) {
        const [x, y] = this.tview.position(point);
        if (m.grid.setShift(x, y)) {
          m.layer.changed();
        }
      }
    }
  }

  /** Positions, visibility ("Show only this mosaic") and opacity (dragging). */
  update() {
    const d = this.tview.data;
    this.follow(0, d ? d.n : 0);
    const only = this.details.only && this.details.loc ? this.details.loc.idx : -1;
    for (const [point, m] of this.byPoint) {
      m.layer.setVisible(!!d && point < d.n && (only < 0 || point === only));
      m.layer.setOpacity(point === this.dragged ? DRAG_OPACITY : 1);
    }
  }

  /**
   * A drag of location `idx` started (on = true) or ended.
   * @param {number} idx
   * @param {boolean} on
   */
  dragging(idx, on) {
    this.dragged = on ? idx : -1;
    this.update();
  }

  /**
   * The mosaic layer of a location (tests).
   * @param {number} point
   * @returns {TileLayer<XYZ> | undefined}
   */
  layerOf(point) {
    return this.byPoint.get(point)?.layer;
  }
}
