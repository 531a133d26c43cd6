/**
 * @module mosaics
 * Navcam mosaics on the map (paper II and III.C, issues 4 and 5).
 *
 * From 50 % zoom each location's mosaic pyramid (`GET /api/mosaics`; its extent is relative
 * to the location) is drawn centred on the location's current corrected position, tiled like
 * the basemap: only the level the zoom needs (overlay.js `chooseLevel` at the overlay grid's
 * resolution) and only the tiles in view are fetched.
 *
 * Dynamic overlaying (III.C): by default the mosaic tiles drawn are exactly those the
 * server's plans list (`GET /api/overlay` for each overlay-grid tile in view, cached per
 * version in a {@link PlanCache}), bottom first; a tile the pipeline skipped is never
 * downloaded.  Drawn directly instead (all their tiles in view at the needed level):
 * - the mosaic being dragged: half transparent, on top, moving live with the location (where
 *   the plans drew it, the plans without it, `&without=`, are drawn once they arrive, so what
 *   it hid shows through);
 * - "Show only this mosaic" (details panel): that mosaic alone;
 * - every mosaic when culling is off (`?overlay=off` in the page URL, or
 *   `rovermap.mosaics.setCulling(false)`): the reference rendering.
 *
 * A location whose correction carries a heading has its mosaic drawn turned about it
 * (`GET /api/traverse` `mosaic_rotations`, mosaics/rotation.js): left out of the server's
 * plans, drawn directly above the planned mosaics (mosaics/planner.js).
 *
 * Everything is drawn by one canvas layer ({@link MosaicOverlay#layer}); each mosaic also
 * has a state layer (`layerOf(point)`, not on the map) holding its visibility ("Show only"),
 * opacity (dragging), draw order (zIndex) and the 50 % limit (maxResolution), and a
 * {@link MovableTileGrid} whose `shift` is the mosaic's current place.
 *
 * This module is the OpenLayers side only: the mosaic list, its state layers, the view's
 * events and the render function.  What a frame draws is decided by mosaics/planner.js (pure,
 * node-tested), drawn by mosaics/painter.js from mosaics/images.js (tile images, fetched
 * through api/client.js) and mosaics/composites.js (composited map tiles).
 *
 * Frame cost (`benchmarks/pan_fps.py`): planned tiles are drawn through per-map-tile
 * composites (made at most COMPOSITES_PER_FRAME a frame, a neighbouring level's shown
 * meanwhile); the canvas is drawn with a margin and, while nothing it shows changed
 * ({@link MosaicOverlay#rev}), pans and zooms only move it (retained.js); tiles are fetched
 * and decoded off the main thread (`createImageBitmap`).
 */
import Layer from 'ol/layer/Layer.js';
import TileGrid from 'ol/tilegrid/TileGrid.js';
import { gridOptions } from './tilegrid.js';
import * as api from './api/client.js';
import { Retained } from './retained.js';
import { PlanCache } from './overlay.js';
import { drawList, planTiles } from './mosaics/planner.js';
import { ImageCache } from './mosaics/images.js';
import { Painter } from './mosaics/painter.js';

export { IMAGE_CACHE } from './mosaics/images.js';

/** Mosaics appear from this zoom percentage (paper II: 50 %). */
export const MOSAIC_MIN_PERCENT = 50;
/** Opacity of the mosaic being dragged (paper II: "partially transparent during the drag"). */
export const DRAG_OPACITY = 0.5;
/** z-index of the mosaics: above the tile layers, below the traverse. */
export const MOSAICS_Z = 1000;
/** The margin is drawn once the zoom has not changed for this long (ms). */
const ZOOM_SETTLE_MS = 300;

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

  /** @returns {import('ol/extent.js').Extent | null} */
  getExtent() {
    const e = super.getExtent();
    const sh = this.shift; // undefined while TileGrid's constructor runs
    return sh && e ? [e[0] + sh[0], e[1] + sh[1], e[2] + sh[0], e[3] + sh[1]] : e;
  }
}

/**
 * A short hash of a string (FNV-1a, 32 bits, hex).
 * @param {string} s
 * @returns {string}
 */
export function hash(s) {
  let h = 0x811c9dc5;
  for (let i = 0; i < s.length; i++) {
    h ^= s.charCodeAt(i);
    h = Math.imul(h, 0x01000193) >>> 0;
  }
  return h.toString(16);
}

/**
 * Culling setting from the page URL: `?overlay=off` (or 0/false/no) turns it off.
 * @param {string} [search]
 * @returns {boolean}
 */
export function cullingFromUrl(search = globalThis.location?.search ?? '') {
  const v = new URLSearchParams(search).get('overlay');
  return !(v && ['off', '0', 'false', 'no'].includes(v.toLowerCase()));
}

/**
 * @typedef {Object} MosaicState
 * @property {Layer} layer           State layer (visibility, opacity, zIndex, maxResolution).
 * @property {MovableTileGrid} grid  `shift`: the location's current position.
 * @property {import('./mosaics/planner.js').MosaicEntry} entry  The `/api/mosaics` entry.
 * @property {number} rank           Place in the stack, bottom first.
 * @property {number} rotation       Degrees clockwise it is drawn turned by about the location
 *   (`GET /api/traverse` `mosaic_rotations`; 0: not rotated).
 */

/**
 * A frame's view of a mosaic (what the planner and the painter read).
 * @param {MosaicState} s
 * @returns {import('./mosaics/planner.js').Mosaic}
 */
function frameMosaic(s) {
  return { entry: s.entry, rank: s.rank, shift: s.grid.shift, visible: s.layer.getVisible(),
    opacity: s.layer.getOpacity(), rotation: s.rotation };
}

/**
 * The planner's and painter's view of an OpenLayers frame state.
 * @param {import('ol/Map.js').FrameState} fs
 * @returns {import('./mosaics/painter.js').Frame}
 */
function frameOf(fs) {
  return { extent: /** @type {number[]} */ (fs.extent), resolution: fs.viewState.resolution,
    pixelRatio: fs.pixelRatio };
}

/** The mosaics. */
export class MosaicOverlay {
  /**
   * @param {import('ol/Map.js').default} map
   * @param {import('./traverse.js').TraverseView} tview
   * @param {import('./details.js').DetailsPanel} details
   * @param {number} fullResolution  Metres per pixel at 100 %.
   * @param {import('ol/proj/Projection.js').default} projection
   * @param {import('./loading.js').LoadingIndicator} loading
   * @param {{culling?: boolean}} [options]  Default culling: from the URL (`?overlay=off`).
   */
  constructor(map, tview, details, fullResolution, projection, loading, options = {}) {
    this.map = map;
    this.tview = tview;
    this.details = details;
    this.fullResolution = fullResolution;
    this.projection = projection;
    this.loading = loading;
    /** @type {boolean} Draw from the server's plans (dynamic overlaying). */
    this.culling = options.culling ?? cullingFromUrl();
    /** @type {Map<number, MosaicState>} */
    this.byPoint = new Map();
    /** @type {number} Location being dragged, or -1. */
    this.dragged = -1;
    /** @type {string} Key of the mosaic list shown (draw orders, pyramids). */
    this.listKey = '';
    this.maxResolution = ((fullResolution * 100) / MOSAIC_MIN_PERCENT) * (1 + 1e-9);
    /** Sprites while dragging (false: the planned tiles drawn directly; tests compare). */
    this.sprited = true;
    /** Resolution of the last frame: composites are made only while it holds still. */
    this.lastResolution = NaN;
    /** Tile images (through api/client.js). */
    this.images = new ImageCache(() => {
      this.busy_();
      this.changed();
    });
    /** A redraw was asked for and not done yet. */
    this.renderPending = false;
    /** @type {{point: number, url: string}[]} What the last frame drew, in order (tests). */
    this.drawn = [];
    this.plans = new PlanCache((z, x, y, signal, without) =>
      api.getOverlay(z, x, y, signal, without),
      () => {
        this.busy_();
        this.changed();
      });
    /** Draws the frames (composites, sprites, tiles). */
    this.painter = new Painter(this.images, () => this.plans.grid);
    /** Pans and zooms move the last picture while nothing in it changed (retained.js); the
     *  container's own class keeps the traverse and places layers above off its canvas. */
    this.retained = Retained.forLayer('rm-mosaics-layer', 'rm-mosaics', { partial: true });
    this.canvas = this.retained.canvas;
    this.container = /** @type {HTMLElement} */ (this.retained.container);
    /** Revision: bumped by every change to what is drawn ({@link changed}). */
    this.rev = 0;
    /** When the resolution last changed (performance.now()). */
    this.lastZoomAt = -Infinity;
    /** @type {ReturnType<typeof setTimeout> | 0} Fills the margin once a zoom settles. */
    this.settleTimer = 0;
    /** The last frame drew nothing (returned the layers' shared canvas). */
    this.lastEmpty = true;
    /** The one layer that draws every mosaic. */
    this.layer = new Layer({
      // OpenLayers passes the previous layer's element as a second argument (not in its types)
      render: (fs, /** @type {HTMLElement | null} */ target = null) =>
        /** @type {HTMLElement} */ (this.render_(fs, target)),
      zIndex: MOSAICS_Z, maxResolution: this.maxResolution,
      properties: { id: 'mosaics', kind: 'mosaics', empty: true },
    });
    map.addLayer(this.layer);
    // a moved view is "loading" until its frame is drawn (tests wait for the tiles it needs)
    const view = map.getView();
    view.on('change:center', () => this.viewChanged_());
    view.on('change:resolution', () => {
      this.lastZoomAt = performance.now();
      this.viewChanged_();
    });
    map.on('postrender', () => {
      if (this.drawn.length && !this.layer.isVisible()) {
        this.drawn = []; // out of range: nothing drawn
      }
      if (this.renderPending && !this.layer.isVisible()) {
        this.renderPending = false; // out of range: nothing to draw
        this.loading.job('mosaics', false);
      }
    });
    tview.onRefresh.push((lo, hi) => this.follow(lo, hi));
  }

  /** Per-mosaic pictures while a location is dragged (painter.js). */
  get sprites() {
    return this.painter.sprites;
  }

  /** Composited map tiles (composites.js). */
  get composites() {
    return this.painter.composites;
  }

  /** Fetch the mosaic list; plans are dropped only when the list changed. */
  async load() {
    /** @type {import('./mosaics/planner.js').MosaicEntry[]} */
    const list = await api.getMosaics();
    list.sort((a, b) => (a.draw_order - b.draw_order) || (a.point - b.point));
    const key = hash(JSON.stringify(list.map((m) => [m.point, m.draw_order, m.tile_url,
      m.info])));
    /** @type {Map<number, MosaicState>} */
    const next = new Map();
    list.forEach((m, rank) => {
      const old = this.byPoint.get(m.point);
      const grid = old && old.entry.tile_url === m.tile_url ? old.grid
        : new MovableTileGrid(gridOptions(m.info));
      const layer = old ? old.layer : new Layer({ render: () => document.createElement('div'),
        maxResolution: this.maxResolution,
        properties: { id: `mosaic-${m.point}`, kind: 'mosaic', point: m.point } });
      layer.setZIndex(MOSAICS_Z + m.draw_order);
      next.set(m.point, { layer, grid, entry: m, rank, rotation: old ? old.rotation : 0 });
    });
    this.byPoint = next;
    this.layer.set('empty', next.size === 0); // the layers panel lists it once it has some
    if (key !== this.listKey) {
      this.listKey = key;
      this.plans.clear();
    }
    this.update();
  }

  /** The version plans are valid for: traverse corrections and the mosaic list. */
  get version() {
    return `${this.tview.data ? this.tview.data.version : -1}|${this.listKey}`;
  }

  /**
   * Move the mosaics of locations [lo, hi) to their current positions (and rotations).
   * @param {number} lo
   * @param {number} hi
   */
  follow(lo, hi) {
    const d = this.tview.data;
    if (!d) {
      return;
    }
    let moved = false;
    for (const [point, m] of this.byPoint) {
      if (point >= lo && point < hi && point < d.n) {
        const [x, y] = this.tview.position(point);
        moved = m.grid.setShift(x, y) || moved;
        const rot = d.rotations?.get(point) ?? 0;
        if (rot !== m.rotation) {
          m.rotation = rot;
          moved = true;
        }
      }
    }
    if (moved) {
      this.changed();
    }
  }

  /** Positions, visibility ("Show only this mosaic"), opacity (dragging), plan version. */
  update() {
    const d = this.tview.data;
    this.follow(0, d ? d.n : 0);
    const only = this.onlyPoint;
    for (const [point, m] of this.byPoint) {
      m.layer.setVisible(!!d && point < d.n && (only < 0 || point === only));
      m.layer.setOpacity(point === this.dragged ? DRAG_OPACITY : 1);
    }
    if (this.dragged < 0) {
      this.plans.setVersion(this.version);
    }
    this.changed();
  }

  /** The location of "Show only this mosaic", or -1. */
  get onlyPoint() {
    return this.details.only && this.details.loc ? this.details.loc.idx : -1;
  }

  /**
   * A drag of location `idx` started (on = true) or ended.
   * @param {number} idx
   * @param {boolean} on
   */
  dragging(idx, on) {
    this.dragged = on ? idx : -1;
    this.sprites.clear();
    this.update();
  }

  /**
   * Culling on (plans) or off (every tile of every mosaic in view).
   * @param {boolean} on
   */
  setCulling(on) {
    this.culling = on;
    this.changed();
  }

  /**
   * The state layer of a location's mosaic.
   * @param {number} point
   * @returns {Layer | undefined}
   */
  layerOf(point) {
    return this.byPoint.get(point)?.layer;
  }

  /** Redraw (and count as loading until the frame is drawn, when the layer is in view). */
  changed() {
    this.rev++;
    this.viewChanged_();
  }

  /** The view moved: redraw (retained.js decides whether the last picture will do). */
  viewChanged_() {
    if (!this.renderPending && this.layer.isVisible()) {
      this.renderPending = true;
      this.loading.job('mosaics', true);
    }
    this.layer.changed();
  }

  /**
   * What to draw in a frame, bottom first (mosaics/planner.js); asks for the plans it needs.
   * @param {import('./mosaics/painter.js').Frame} frame
   * @param {number[]} ext  The extent to fill.
   * @returns {import('./mosaics/planner.js').DrawEntry[]}
   */
  drawList_(frame, ext) {
    if (!this.tview.data) {
      return [];
    }
    const mosaics = [...this.byPoint.values()].map(frameMosaic);
    const view = { extent: ext, resolution: frame.resolution };
    const only = this.onlyPoint;
    const plans = this.culling && only < 0
      ? this.plans.want(planTiles(mosaics, view, this.plans.grid), this.dragged).plans : [];
    return drawList(mosaics, view, this.plans.grid,
      { culling: this.culling, only, dragged: this.dragged, plans });
  }

  /** Update the loading indicator. */
  busy_() {
    this.loading.job('mosaic tiles', this.images.loading > 0);
    this.loading.job('overlay plans', this.plans.busy);
  }

  /**
   * The custom layer's render function: draw the frame's tiles on {@link canvas}, then onto
   * the canvas the layers below drew into (`target`, when it is one of the frame's size), so
   * that the layers above (places, traverse) keep sharing it; else return our canvas.
   * @param {import('ol/Map.js').FrameState} fs
   * @param {HTMLElement | null} [target]
   * @returns {HTMLElement | null}
   */
  render_(fs, target) {
    const res = fs.viewState.resolution;
    if (this.dragged < 0 && this.retained.reuse(fs, this.rev)) {
      // nothing it shows changed and the view only moved: the last picture, moved
      this.lastResolution = res;
      this.renderPending = false;
      this.loading.job('mosaics', false);
      return this.lastEmpty ? (target ?? null) : this.container;
    }
    // drawn with a margin round the view, so that pans and zooms can move it (retained.js);
    // not while a location is dragged (its mosaics move: every frame is drawn anyway), and
    // the margin left empty while the zoom changes (each zoom step would load and compose
    // it for nothing): it is filled ZOOM_SETTLE_MS after the last step
    const zooming = performance.now() - this.lastZoomAt < ZOOM_SETTLE_MS;
    const { fs: g, ctx } = this.dragged >= 0 ? { fs, ...this.retained.plain(fs) }
      : this.retained.begin(fs, this.rev, !zooming);
    const frame = frameOf(g);
    const content = zooming ? /** @type {number[]} */ (fs.extent) : frame.extent;
    if (zooming && !this.settleTimer) {
      this.settleTimer = setTimeout(() => {
        this.settleTimer = 0;
        this.changed();
      }, ZOOM_SETTLE_MS + 20);
    }
    const list = this.drawList_(frame, content);
    const needed = new Set(list.map((t) => t.url));
    const stable = res === this.lastResolution;
    this.lastResolution = res;
    /** @type {{point: number, url: string}[]} */
    const drawn = [];
    const planned = list.filter((t) => t.planned);
    // while a location is dragged the mosaics move every frame: per-mosaic sprites, moved
    // (or, for the tests' reference, the tiles one by one); else per-map-tile composites
    const oneByOne = this.dragged >= 0 && !this.sprited;
    let more = false;
    if (planned.length && this.dragged >= 0) {
      more = !oneByOne && this.painter.drawSprites(ctx, frame, planned, drawn);
    } else if (planned.length) {
      more = this.painter.drawComposited(ctx, frame, planned, drawn, stable,
        /** @type {number[]} */ (fs.extent), content) || !stable;
    }
    for (const t of list) {
      if (!t.planned || oneByOne) {
        this.painter.drawEntry(ctx, frame, t, null, drawn);
      }
    }
    ctx.globalAlpha = 1;
    this.drawn = drawn;
    this.images.trim(needed);
    this.renderPending = false;
    this.loading.job('mosaics', false);
    this.busy_();
    if (more) {
      // composites are made once the resolution holds, a few a frame: the next frames (the
      // view counts as loading until they are done)
      this.changed();
    }
    this.lastEmpty = !list.length;
    // The mosaics get a canvas of their own above the basemap layers' shared canvas; the
    // traverse, places and tool layers above them start a new shared canvas on top.
    return list.length ? this.container : (target ?? null);
  }

  /**
   * Counters (tests, benchmark).
   * @returns {{tiles: number, urls: number, plans: number, planErrors: number, drawn: number}}
   */
  stats() {
    return { tiles: this.images.fetches, urls: this.images.requested.size,
      plans: this.plans.requests, planErrors: this.plans.errors, drawn: this.drawn.length };
  }
}
