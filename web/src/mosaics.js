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
 * Everything is drawn by one canvas layer ({@link MosaicOverlay#layer}); each mosaic also
 * has a state layer (`layerOf(point)`, not on the map) holding its visibility ("Show only"),
 * opacity (dragging), draw order (zIndex) and the 50 % limit (maxResolution), and a
 * {@link MovableTileGrid} whose `shift` is the mosaic's current place.
 *
 * Frame cost (`benchmarks/pan_fps.py`): planned tiles are drawn through per-map-tile
 * composites (made at most COMPOSITES_PER_FRAME a frame, a neighbouring level's shown
 * meanwhile); the canvas is drawn with a margin and, while nothing it shows changed
 * ({@link MosaicOverlay#rev}), pans and zooms only move it (retained.js); tiles are fetched
 * and decoded off the main thread (`createImageBitmap`).
 */
import Layer from 'ol/layer/Layer.js';
import TileGrid from 'ol/tilegrid/TileGrid.js';
import { gridOptions, tileUrl } from './tilegrid.js';
import * as api from './api/client.js';
import { Retained } from './retained.js';
import {
  PlanCache, chooseLevel, gridResolution, gridTileBounds, gridTilesIn, gridZ, mosaicTileBounds, mosaicTilesIn,
  unionPlans,
} from './overlay.js';

/** Mosaics appear from this zoom percentage (paper II: 50 %). */
export const MOSAIC_MIN_PERCENT = 50;
/** Opacity of the mosaic being dragged (paper II: "partially transparent during the drag"). */
export const DRAG_OPACITY = 0.5;
/** z-index of the mosaics: above the tile layers, below the traverse. */
export const MOSAICS_Z = 1000;
/** Map-tile composites kept (each at most ~362 x 362 px): two zoom levels of a view and its
 * margin. */
const COMPOSITES = 160;
/** Composites made in one frame (each draws all the mosaic tiles planned in its map tile). */
const COMPOSITES_PER_FRAME = 8;
/** The margin is drawn once the zoom has not changed for this long (ms). */
const ZOOM_SETTLE_MS = 300;
/** Sprites made in one frame while a location is dragged (each draws one mosaic's tiles). */
const SPRITES_PER_FRAME = 48;
/** Decoded tile images kept (256 KB each at 256 px). */
export const IMAGE_CACHE = 600;
/** Coarser loaded levels tried while a tile loads (no downloads). */
const FALLBACK_LEVELS = 4;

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
 * @property {any} entry             The `/api/mosaics` entry.
 * @property {number} rank           Place in the stack, bottom first.
 */

/**
 * @typedef {Object} DrawEntry  One mosaic tile to draw this frame.
 * @property {MosaicState} m
 * @property {number} z
 * @property {number} x
 * @property {number} y
 * @property {string} url
 * @property {boolean} [planned]  From the server's plans (drawn through composites).
 */

/**
 * @typedef {Object} TileImage
 * @property {ImageBitmap | null} img  Decoded (off the main thread) once loaded.
 * @property {'loading' | 'loaded' | 'error'} state
 * @property {AbortController} ctl
 */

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
    /** @type {Map<string, {ckey: string, res: number, pr: number, canvas: HTMLCanvasElement}>}
     *   Composited map tiles
     *   (overlay grid "z/x/y"), least recently used first; see drawComposited_. */
    this.composites = new Map();
    /** @type {Map<number, {key: string, res: number, pr: number, rect: number[],
     *   shift: number[], canvas: HTMLCanvasElement}>} Per-mosaic pictures of its planned
     *   tiles while a location is dragged; see drawSprites_. */
    this.sprites = new Map();
    /** Sprites while dragging (false: the planned tiles drawn directly; tests compare). */
    this.sprited = true;
    /** Resolution of the last frame: composites are made only while it holds still. */
    this.lastResolution = NaN;
    /** @type {Map<string, TileImage>} url -> image, least recently used first. */
    this.images = new Map();
    /** @type {Set<string>} Every tile URL this page asked for (tests, benchmark). */
    this.requested = new Set();
    /** Tile image requests made (a URL evicted and needed again counts twice). */
    this.fetches = 0;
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
    /** Pans and zooms move the last picture while nothing in it changed (retained.js); the
     *  container's own class keeps the traverse and places layers above off its canvas. */
    this.retained = Retained.forLayer('rm-mosaics-layer', 'rm-mosaics', { partial: true });
    this.canvas = this.retained.canvas;
    this.container = /** @type {HTMLElement} */ (this.retained.container);
    /** Revision: bumped by every change to what is drawn ({@link changed}). */
    this.rev = 0;
    /** When the resolution last changed (performance.now()). */
    this.lastZoomAt = -Infinity;
    /** Timer that fills the margin once a zoom settles (0: none). */
    this.settleTimer = 0;
    /** The last frame drew nothing (returned the layers' shared canvas). */
    this.lastEmpty = true;
    /** The one layer that draws every mosaic. */
    this.layer = new Layer({
      // OpenLayers passes the previous layer's element as a second argument (untyped).
      render: /** @type {any} */ ((/** @type {any} */ fs, /** @type {any} */ target) =>
        this.render_(fs, target)),
      zIndex: MOSAICS_Z, maxResolution: this.maxResolution,
      properties: { id: 'mosaics', kind: 'mosaics' },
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

  /** Fetch the mosaic list; plans are dropped only when the list changed. */
  async load() {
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
      const layer = old ? old.layer : new Layer({ render: () => /** @type {any} */ (null),
        maxResolution: this.maxResolution,
        properties: { id: `mosaic-${m.point}`, kind: 'mosaic', point: m.point } });
      layer.setZIndex(MOSAICS_Z + m.draw_order);
      next.set(m.point, { layer, grid, entry: m, rank });
    });
    this.byPoint = next;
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
   * Move the mosaics of locations [lo, hi) to their current positions.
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
   * Every tile of mosaic `m` in box `b` at the level for map resolution `mres`.
   * @param {MosaicState} m
   * @param {number[]} b
   * @param {number} mres
   * @returns {DrawEntry[]}
   */
  direct_(m, b, mres) {
    const info = m.entry.info;
    const [px, py] = m.grid.shift;
    const mz = chooseLevel(info, mres);
    return mosaicTilesIn(info, px, py, mz, b).map(([z, x, y]) =>
      ({ m, z, x, y, url: tileUrl(m.entry.tile_url, z, x, y) }));
  }

  /**
   * What to draw in a frame, bottom first.
   * @param {import('ol/Map.js').FrameState} fs
   * @param {number[]} [ext]  The extent to fill (default the frame's).
   * @returns {DrawEntry[]}
   */
  drawList_(fs, ext = fs.extent) {
    if (!ext || !this.tview.data) {
      return [];
    }
    const grid = this.plans.grid;
    const gz = gridZ(grid, fs.viewState.resolution);
    const mres = gridResolution(grid, gz);
    const shown = (/** @type {MosaicState | undefined} */ m) => !!m && m.layer.getVisible();
    const inView = (/** @type {MosaicState} */ m) => {
      const e = m.grid.getExtent();
      return e[0] < ext[2] && ext[0] < e[2] && e[1] < ext[3] && ext[1] < e[3];
    };
    const only = this.onlyPoint;
    /** @type {DrawEntry[]} */
    let out = [];
    if (only >= 0) {
      const m = this.byPoint.get(only);
      return shown(m) && inView(/** @type {MosaicState} */ (m))
        ? this.direct_(/** @type {MosaicState} */ (m), ext, mres) : [];
    }
    const sorted = [...this.byPoint.values()].sort((a, b) => a.rank - b.rank);
    if (this.culling) {
      // plans only for the map tiles that some mosaic meets (none before the list loads)
      const boxes = sorted.filter((m) => shown(m) && inView(m)).map((m) => m.grid.getExtent());
      const tiles = gridTilesIn(grid, gz, ext).filter(([z, x, y]) => {
        const b = gridTileBounds(grid, z, x, y);
        return boxes.some((e) => e[0] < b[2] && b[0] < e[2] && e[1] < b[3] && b[1] < e[3]);
      });
      const { plans } = this.plans.want(tiles, this.dragged);
      const rank = (/** @type {number} */ p) => this.byPoint.get(p)?.rank ?? -1;
      for (const t of unionPlans(plans, rank)) {
        const m = this.byPoint.get(t.point);
        if (m && t.point !== this.dragged && shown(m)) {
          out.push({ m, z: t.z, x: t.x, y: t.y, url: t.url, planned: true });
        }
      }
    } else {
      for (const m of sorted) {
        if (m.entry.point !== this.dragged && shown(m) && inView(m)) {
          out = out.concat(this.direct_(m, ext, mres));
        }
      }
    }
    const dm = this.byPoint.get(this.dragged);
    if (dm && shown(dm) && inView(dm)) {
      out = out.concat(this.direct_(dm, ext, mres));
    }
    return out;
  }

  /**
   * The image of a tile URL, requested on first use.
   * @param {string} url
   * @returns {TileImage}
   */
  image_(url) {
    let t = this.images.get(url);
    if (t) {
      this.images.delete(url); // most recently used last
      this.images.set(url, t);
      return t;
    }
    // fetched and decoded off the main thread (createImageBitmap of the blob): drawing a
    // decoded bitmap costs no decode in the frame that first draws it
    const ctl = new AbortController();
    /** @type {TileImage} */
    const tile = { img: null, state: 'loading', ctl };
    t = tile;
    const done = (/** @type {ImageBitmap | null} */ bm) => {
      if (ctl.signal.aborted) {
        bm?.close();
        return;
      }
      tile.img = bm;
      tile.state = bm ? 'loaded' : 'error';
      this.busy_();
      this.changed();
    };
    fetch(api.url(url), { signal: ctl.signal })
      .then((r) => (r.ok ? r.blob() : Promise.reject(new Error(`${r.status} ${url}`))))
      .then((b) => createImageBitmap(b))
      .then(done, (err) => {
        if (err?.name !== 'AbortError') {
          done(null);
        }
      });
    this.images.set(url, t);
    this.requested.add(url);
    this.fetches++;
    return t;
  }

  /** Update the loading indicator. */
  busy_() {
    let n = 0;
    for (const t of this.images.values()) {
      n += t.state === 'loading' ? 1 : 0;
    }
    this.loading.job('mosaic tiles', n > 0);
    this.loading.job('overlay plans', this.plans.busy);
  }

  /**
   * Drop images not needed now: cancel loads, keep at most IMAGE_CACHE.
   * @param {Set<string>} needed
   */
  trim_(needed) {
    for (const [url, t] of this.images) {
      if (t.state === 'loading' && !needed.has(url)) {
        t.ctl.abort();
        this.images.delete(url);
      }
    }
    let extra = this.images.size - IMAGE_CACHE;
    for (const url of this.images.keys()) {
      if (extra <= 0) {
        break;
      }
      if (!needed.has(url)) {
        this.images.get(url)?.img?.close();
        this.images.delete(url);
        extra--;
      }
    }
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
    const content = /** @type {number[]} */ (zooming ? fs.extent : g.extent);
    if (zooming && !this.settleTimer) {
      this.settleTimer = setTimeout(() => {
        this.settleTimer = 0;
        this.changed();
      }, ZOOM_SETTLE_MS + 20);
    }
    const list = this.drawList_(g, content);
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
      more = !oneByOne && this.drawSprites_(ctx, g, planned, drawn);
    } else if (planned.length) {
      more = this.drawComposited_(ctx, g, planned, drawn, stable,
        /** @type {number[]} */ (fs.extent), content) || !stable;
    }
    for (const t of list) {
      if (!t.planned || oneByOne) {
        this.drawEntry_(ctx, g, t, null, drawn);
      }
    }
    ctx.globalAlpha = 1;
    this.drawn = drawn;
    this.trim_(needed);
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
   * Device-pixel rectangle [x0, y0, x1, y1] of box `b` in the "world" pixel grid of the
   * frame's resolution (pixel 0 at the overlay grid's origin): integers that do not change
   * while the view pans, so a composite drawn once lines up in every later frame.
   * @param {import('ol/Map.js').FrameState} fs
   * @param {number[]} b
   * @returns {number[]}
   */
  worldRect_(fs, b) {
    const k = fs.pixelRatio / fs.viewState.resolution;
    const o = this.plans.grid.origin;
    return [Math.round((b[0] - o[0]) * k), Math.round((o[1] - b[3]) * k),
      Math.round((b[2] - o[0]) * k), Math.round((o[1] - b[1]) * k)];
  }

  /**
   * The world pixel (worldRect_) at the map canvas's top-left corner, rounded.
   * @param {import('ol/Map.js').FrameState} fs
   * @returns {number[]}
   */
  viewOrigin_(fs) {
    const ext = /** @type {number[]} */ (fs.extent);
    const k = fs.pixelRatio / fs.viewState.resolution;
    const o = this.plans.grid.origin;
    return [Math.round((ext[0] - o[0]) * k), Math.round((o[1] - ext[3]) * k)];
  }

  /**
   * Draw one mosaic tile (or, while it loads, a coarser level already here); `ox`, `oy`
   * shift the device pixels (0, 0: the map canvas).
   * @param {CanvasRenderingContext2D} ctx
   * @param {import('ol/Map.js').FrameState} fs
   * @param {DrawEntry} t
   * @param {number[] | null} origin  The world pixel (worldRect_) at the target's top-left
   *   corner; null: the map canvas's (viewOrigin_).
   * @param {{point: number, url: string}[] | null} drawn  Loaded tiles drawn are added here.
   * @returns {boolean} The tile itself was drawn (loaded).
   */
  drawEntry_(ctx, fs, t, origin, drawn) {
    const info = t.m.entry.info;
    const [px, py] = t.m.grid.shift;
    const b = mosaicTileBounds(info, px, py, t.z, t.x, t.y);
    // world pixels for every path (map canvas, composites): the same rounding everywhere
    const r = this.worldRect_(fs, b);
    const o = origin ?? this.viewOrigin_(fs);
    const x0 = r[0] - o[0];
    const y0 = r[1] - o[1];
    const dw = r[2] - r[0];
    const dh = r[3] - r[1];
    if (dw <= 0 || dh <= 0) {
      return false;
    }
    ctx.globalAlpha = t.m.layer.getOpacity();
    const tileRes = info.resolution * 2 ** (info.max_zoom - t.z);
    ctx.imageSmoothingEnabled = fs.viewState.resolution >= tileRes * 0.999;
    const im = this.image_(t.url);
    if (im.state === 'loaded') {
      ctx.drawImage(/** @type {ImageBitmap} */ (im.img), x0, y0, dw, dh);
      drawn?.push({ point: t.m.entry.point, url: t.url });
      return true;
    }
    // while it loads: a coarser level already here, magnified (nothing is downloaded)
    const ts = info.tile_size;
    for (let d = 1; d <= FALLBACK_LEVELS && t.z - d >= 0; d++) {
      const url = tileUrl(t.m.entry.tile_url, t.z - d, t.x >> d, t.y >> d);
      const parent = this.images.get(url);
      if (parent && parent.state === 'loaded') {
        const k = 2 ** d;
        const sw = ts / k;
        ctx.drawImage(/** @type {ImageBitmap} */ (parent.img), (t.x % k) * sw, (t.y % k) * sw, sw, sw, x0, y0, dw, dh);
        break;
      }
    }
    return false;
  }

  /**
   * Draw the planned tiles through per-map-tile composites: for each overlay-grid tile in
   * view, the planned mosaic tiles meeting it, clipped to it and drawn once into a canvas of
   * its own at the frame's resolution (kept while the same tiles, places and opacities are
   * drawn there and all are loaded), then that canvas is blitted.  Panning then costs a few
   * blits a frame instead of hundreds of mosaic tiles (the browser rasterises every
   * `drawImage` again on each frame): `benchmarks/pan_fps.py`.
   * @param {CanvasRenderingContext2D} ctx
   * @param {import('ol/Map.js').FrameState} fs
   * @param {DrawEntry[]} planned  In stack order.
   * @param {{point: number, url: string}[]} drawn
   * @param {boolean} stable  The resolution is the last frame's: composites may be made.
   *   While it changes (a zoom animation) a composite of the same tiles made at another
   *   resolution is drawn scaled, as map libraries draw their tiles during a zoom.
   * @param {number[]} view  The view's own extent (`fs` has it grown by the margin): at most
   *   COMPOSITES_PER_FRAME composites are made a frame, those in view first; the rest are
   *   drawn scaled or directly in view, left out in the margin, and made in later frames.
   * @param {number[]} ext  The extent to fill: the frame's, or only the view while zooming.
   * @returns {boolean}  Some composites are still to be made (draw again next frame).
   */
  drawComposited_(ctx, fs, planned, drawn, stable, view, ext) {
    const grid = this.plans.grid;
    const gz = gridZ(grid, fs.viewState.resolution);
    const [vx, vy] = this.viewOrigin_(fs);
    const res = fs.viewState.resolution;
    // per entry, once a frame: its footprint, what a composite depends on, whether it is here
    const boxes = planned.map((t) => mosaicTileBounds(t.m.entry.info, t.m.grid.shift[0],
      t.m.grid.shift[1], t.z, t.x, t.y));
    const keys = planned.map((t) =>
      `${t.url}@${t.m.grid.shift[0]},${t.m.grid.shift[1]}*${t.m.layer.getOpacity()}`);
    const loaded = planned.map((t) => this.image_(t.url).state === 'loaded');
    /** @type {Set<number>} Entries meeting a map tile in view. */
    const used = new Set();
    const meets = (/** @type {number[]} */ b) =>
      b[0] < view[2] && view[0] < b[2] && b[1] < view[3] && view[1] < b[3];
    const cells = gridTilesIn(grid, gz, ext).map((t) => {
      const tb = gridTileBounds(grid, t[0], t[1], t[2]);
      return { t, tb, inView: meets(tb) };
    }).sort((a, b) => Number(b.inView) - Number(a.inView));
    let made = 0;
    let deferred = false;
    for (const { t: [z, x, y], tb, inView } of cells) {
      const idx = [];
      for (let i = 0; i < planned.length; i++) {
        const b = boxes[i];
        if (b[0] < tb[2] && tb[0] < b[2] && b[1] < tb[3] && tb[1] < b[3]) {
          idx.push(i);
        }
      }
      if (!idx.length) {
        continue;
      }
      idx.forEach((i) => used.add(i));
      const r = this.worldRect_(fs, tb);
      const cw = r[2] - r[0];
      const ch = r[3] - r[1];
      const ckey = idx.map((i) => keys[i]).join(';');
      const tkey = `${z}/${x}/${y}`;
      let comp = this.composites.get(tkey);
      const same = comp?.ckey === ckey;
      const exact = same && comp?.res === res && comp?.pr === fs.pixelRatio;
      if (!exact && !(same && !stable)) { // remade, unless a scaled one will do for now
        const old = same ? comp : undefined;
        comp = undefined;
        if (stable && made >= COMPOSITES_PER_FRAME) {
          deferred = true;
          comp = old; // drawn scaled for now
        } else if (stable && idx.every((i) => loaded[i]) && cw > 0 && ch > 0) {
          made++;
          comp = { ckey, res, pr: fs.pixelRatio,
            canvas: this.paint_(fs, idx.map((i) => planned[i]), r) };
          this.composites.set(tkey, comp);
          if (this.composites.size > COMPOSITES) {
            this.composites.delete(/** @type {string} */ (this.composites.keys().next().value));
          }
        }
      } else if (comp) {
        this.composites.delete(tkey); // most recently used last
        this.composites.set(tkey, comp);
      }
      if (comp) {
        ctx.globalAlpha = 1;
        ctx.imageSmoothingEnabled = true;
        if (comp.res === res) {
          ctx.drawImage(comp.canvas, r[0] - vx, r[1] - vy);
        } else {
          ctx.drawImage(comp.canvas, r[0] - vx, r[1] - vy, cw, ch);
        }
      } else if (this.drawFallback_(ctx, z, x, y, r, vx, vy)) {
        deferred = true; // a neighbouring level's composites for now: this one comes later
      } else if (inView || !deferred) {
        // not all loaded yet (or not made yet): the tiles directly, clipped to this map tile
        ctx.save();
        ctx.beginPath();
        ctx.rect(r[0] - vx, r[1] - vy, cw, ch);
        ctx.clip();
        for (const i of idx) {
          this.drawEntry_(ctx, fs, planned[i], [vx, vy], null);
        }
        ctx.restore();
      }
    }
    for (const i of used) {
      if (loaded[i]) {
        drawn.push({ point: planned[i].m.entry.point, url: planned[i].url });
      }
    }
    return deferred;
  }

  /**
   * Draw the planned tiles while a location is dragged.  Fabric stretch moves every mosaic
   * between the dragged location's corrected neighbours a little each frame, each by a
   * translation of its own, so per-map-tile composites would be stale every frame.  Instead
   * each mosaic's planned tiles in view are drawn once into a canvas of its own (a sprite,
   * at most SPRITES_PER_FRAME a frame; the others directly meanwhile) and blitted, bottom
   * first, at the mosaic's current place.
   * @param {CanvasRenderingContext2D} ctx
   * @param {import('ol/Map.js').FrameState} fs
   * @param {DrawEntry[]} planned  In stack order (a mosaic's entries are consecutive).
   * @param {{point: number, url: string}[]} drawn
   * @returns {boolean}  Some sprites are still to be made.
   */
  drawSprites_(ctx, fs, planned, drawn) {
    const [vx, vy] = this.viewOrigin_(fs);
    const res = fs.viewState.resolution;
    const pr = fs.pixelRatio;
    const k = pr / res;
    let made = 0;
    let more = false;
    for (let a = 0; a < planned.length;) {
      const m = planned[a].m;
      let b = a;
      while (b < planned.length && planned[b].m === m) {
        b++;
      }
      const group = planned.slice(a, b);
      a = b;
      const key = group.map((t) => t.url).join(';');
      const [sx, sy] = m.grid.shift;
      let sp = this.sprites.get(m.entry.point);
      if (!sp || sp.key !== key || sp.res !== res || sp.pr !== pr) {
        sp = undefined;
        const loaded = group.every((t) => this.image_(t.url).state === 'loaded');
        if (loaded && made < SPRITES_PER_FRAME) {
          made++;
          const info = m.entry.info;
          const bx = group.map((t) => mosaicTileBounds(info, sx, sy, t.z, t.x, t.y));
          const rect = this.worldRect_(fs, [Math.min(...bx.map((q) => q[0])),
            Math.min(...bx.map((q) => q[1])), Math.max(...bx.map((q) => q[2])),
            Math.max(...bx.map((q) => q[3]))]);
          sp = { key, res, pr, rect, shift: [sx, sy], canvas: this.paint_(fs, group, rect) };
          this.sprites.set(m.entry.point, sp);
        } else {
          more = more || loaded;
        }
      }
      if (sp) {
        ctx.globalAlpha = m.layer.getOpacity();
        ctx.drawImage(sp.canvas, sp.rect[0] + Math.round((sx - sp.shift[0]) * k) - vx,
          sp.rect[1] - Math.round((sy - sp.shift[1]) * k) - vy);
        for (const t of group) {
          drawn.push({ point: m.entry.point, url: t.url });
        }
      } else {
        for (const t of group) {
          this.drawEntry_(ctx, fs, t, [vx, vy], drawn);
        }
      }
    }
    ctx.globalAlpha = 1;
    return more;
  }

  /**
   * A canvas covering world-pixel rect `r` (worldRect_) with `entries` drawn on it, bottom
   * first: a composite or a sprite.
   * @param {import('ol/Map.js').FrameState} fs
   * @param {DrawEntry[]} entries  All loaded.
   * @param {number[]} r
   * @returns {HTMLCanvasElement}
   */
  paint_(fs, entries, r) {
    const c = document.createElement('canvas');
    c.width = Math.max(1, r[2] - r[0]);
    c.height = Math.max(1, r[3] - r[1]);
    const ctx = /** @type {CanvasRenderingContext2D} */ (c.getContext('2d'));
    for (const t of entries) {
      this.drawEntry_(ctx, fs, t, r, null);
    }
    return c;
  }

  /**
   * Draw map tile (z, x, y) at world rect `r` from the composites of the next finer level
   * (all four children) or of the next coarser one (its quarter of the parent), scaled: what
   * a zoom shows for the few frames until the tile's own composite is made.  They were made
   * for the same place from plans of another level, so they may differ in a few specks.
   * @param {CanvasRenderingContext2D} ctx
   * @param {number} z
   * @param {number} x
   * @param {number} y
   * @param {number[]} r
   * @param {number} vx
   * @param {number} vy
   * @returns {boolean}  Something was drawn.
   */
  drawFallback_(ctx, z, x, y, r, vx, vy) {
    const kids = [[0, 0], [1, 0], [0, 1], [1, 1]].map(([i, j]) =>
      this.composites.get(`${z + 1}/${2 * x + i}/${2 * y + j}`));
    ctx.globalAlpha = 1;
    ctx.imageSmoothingEnabled = true;
    const hw = (r[2] - r[0]) / 2;
    const hh = (r[3] - r[1]) / 2;
    if (kids.every(Boolean)) {
      kids.forEach((c, k) => {
        ctx.drawImage(/** @type {any} */ (c).canvas, r[0] - vx + (k % 2) * hw,
          r[1] - vy + (k >> 1) * hh, hw, hh);
      });
      return true;
    }
    const parent = this.composites.get(`${z - 1}/${x >> 1}/${y >> 1}`);
    if (!parent) {
      return false;
    }
    const pw = parent.canvas.width / 2;
    const ph = parent.canvas.height / 2;
    ctx.drawImage(parent.canvas, (x & 1) * pw, (y & 1) * ph, pw, ph, r[0] - vx, r[1] - vy,
      2 * hw, 2 * hh);
    return true;
  }

  /**
   * Counters (tests, benchmark).
   * @returns {{tiles: number, urls: number, plans: number, planErrors: number, drawn: number}}
   */
  stats() {
    return { tiles: this.fetches, urls: this.requested.size, plans: this.plans.requests,
      planErrors: this.plans.errors, drawn: this.drawn.length };
  }
}
