/**
 * @module mosaics/painter
 * Draws a frame's draw list (planner.js) on a canvas: planned tiles through per-map-tile
 * composites (composites.js), the mosaics moving in a drag through per-mosaic sprites, the
 * rest tile by tile, each tile (or, while it loads, a coarser level already here) from the
 * image cache (images.js).  No OpenLayers: a frame is its extent, resolution and pixel ratio.
 *
 * Every path draws in "world" pixels: device pixels of the frame's resolution counted from
 * the overlay grid's origin, rounded; integers that do not change while the view pans, so a
 * composite drawn once lines up in every later frame.
 *
 * A rotated mosaic (`rotation`, mosaics/rotation.js) has each tile drawn on the canvas turned
 * about the location's pixel ({@link Painter#drawEntry}); the planner sends only unrotated
 * mosaics through composites and sprites, so they are drawn exactly as before.
 */
import { gridTileBounds, gridTilesIn, gridZ, mosaicTileBounds } from '../overlay.js';
import { tileUrl } from '../tilegrid.js';
import { CompositeCache } from './composites.js';
import { meets } from './planner.js';
import { turnAbout } from './rotation.js';

/** Composites made in one frame (each draws all the mosaic tiles planned in its map tile). */
export const COMPOSITES_PER_FRAME = 8;
/** Sprites made in one frame while a location is dragged (each draws one mosaic's tiles). */
export const SPRITES_PER_FRAME = 48;
/** Device pixels a turned mosaic's tiles overlap their east and south neighbours by: drawn
 * at a slant, tile edges are antialiased, and two half-covered edge pixels would leave a
 * faint see-through seam (the image stretched by at most 1/128: under a pixel). */
export const TURNED_OVERLAP = 1;
/** Coarser loaded levels tried while a tile loads (no downloads). */
export const FALLBACK_LEVELS = 4;

/**
 * @typedef {Object} Frame  What a frame covers.
 * @property {number[]} extent     [xmin, ymin, xmax, ymax] of the canvas, site metres.
 * @property {number} resolution   Metres per CSS pixel.
 * @property {number} pixelRatio   Device pixels per CSS pixel.
 */

/**
 * @typedef {Object} Sprite  One mosaic's planned tiles in view, drawn once while it moves.
 * @property {string} key          Its tiles' URLs.
 * @property {number} res
 * @property {number} pr
 * @property {number[]} rect       World-pixel rect it covers when drawn.
 * @property {number[]} shift      The mosaic's place when drawn.
 * @property {HTMLCanvasElement} canvas
 */

/** @typedef {{point: number, url: string}} Drawn  A loaded tile drawn (tests). */

/** @typedef {import('./planner.js').DrawEntry} DrawEntry */

/** The painter. */
export class Painter {
  /**
   * @param {import('./images.js').ImageCache} images
   * @param {() => import('../overlay.js').Grid} grid  The overlay grid (it comes with the
   *   plans): world pixels count from its origin, composites are of its tiles.
   */
  constructor(images, grid) {
    this.images = images;
    this.grid = grid;
    this.composites = new CompositeCache();
    /** @type {Map<number, Sprite>} Per-mosaic pictures while a location is dragged. */
    this.sprites = new Map();
  }

  /**
   * Device-pixel rectangle [x0, y0, x1, y1] of box `b` in the world pixels of the frame.
   * @param {Frame} fs
   * @param {number[]} b
   * @returns {number[]}
   */
  worldRect(fs, b) {
    const k = fs.pixelRatio / fs.resolution;
    const o = this.grid().origin;
    return [Math.round((b[0] - o[0]) * k), Math.round((o[1] - b[3]) * k),
      Math.round((b[2] - o[0]) * k), Math.round((o[1] - b[1]) * k)];
  }

  /**
   * The world pixel at the frame canvas's top-left corner.
   * @param {Frame} fs
   * @returns {number[]}
   */
  viewOrigin(fs) {
    const k = fs.pixelRatio / fs.resolution;
    const o = this.grid().origin;
    return [Math.round((fs.extent[0] - o[0]) * k), Math.round((o[1] - fs.extent[3]) * k)];
  }

  /**
   * Draw one mosaic tile (or, while it loads, a coarser level already here).
   * @param {CanvasRenderingContext2D} ctx
   * @param {Frame} fs
   * @param {DrawEntry} t
   * @param {number[] | null} origin  The world pixel at the target's top-left corner; null:
   *   the frame canvas's ({@link viewOrigin}).
   * @param {Drawn[] | null} drawn  Loaded tiles drawn are added here.
   * @returns {boolean} The tile itself was drawn (loaded).
   */
  drawEntry(ctx, fs, t, origin, drawn) {
    const o = origin ?? this.viewOrigin(fs);
    const rot = t.m.rotation;
    if (!rot) {
      return this.drawTile_(ctx, fs, t, o, drawn);
    }
    // turned about the location: the canvas's origin moved to its pixel and turned, the tile
    // drawn as if unrotated relative to it
    const [lx, ly] = this.locationPixel(fs, t.m.shift, o);
    ctx.save();
    turnAbout(ctx, lx, ly, rot);
    try {
      return this.drawTile_(ctx, fs, t, [o[0] + lx, o[1] + ly], drawn, TURNED_OVERLAP);
    } finally {
      ctx.restore();
    }
  }

  /**
   * The pixel of site point `p` on a target whose top-left corner is world pixel `origin`
   * (not rounded: the centre a rotated mosaic turns about).
   * @param {Frame} fs
   * @param {number[]} p
   * @param {number[]} origin
   * @returns {number[]}
   */
  locationPixel(fs, p, origin) {
    const k = fs.pixelRatio / fs.resolution;
    const g = this.grid().origin;
    return [(p[0] - g[0]) * k - origin[0], (g[1] - p[1]) * k - origin[1]];
  }

  /**
   * {@link drawEntry} without the rotation: the tile in its unrotated place.
   * @param {CanvasRenderingContext2D} ctx
   * @param {Frame} fs
   * @param {DrawEntry} t
   * @param {number[]} o  The world pixel at the target's top-left corner.
   * @param {Drawn[] | null} drawn
   * @param {number} [grow=0]  Pixels added to its width and height (turned tiles overlap
   *   their east and south neighbours so that no antialiased seam shows between them).
   * @returns {boolean}
   */
  drawTile_(ctx, fs, t, o, drawn, grow = 0) {
    const info = t.m.entry.info;
    const [px, py] = t.m.shift;
    const b = mosaicTileBounds(info, px, py, t.z, t.x, t.y);
    const r = this.worldRect(fs, b);
    const x0 = r[0] - o[0];
    const y0 = r[1] - o[1];
    const dw = r[2] - r[0];
    const dh = r[3] - r[1];
    if (dw <= 0 || dh <= 0) {
      return false;
    }
    ctx.globalAlpha = t.m.opacity;
    const tileRes = info.resolution * 2 ** (info.max_zoom - t.z);
    ctx.imageSmoothingEnabled = fs.resolution >= tileRes * 0.999;
    const im = this.images.get(t.url);
    if (im.state === 'loaded' && im.img) {
      ctx.drawImage(im.img, x0, y0, dw + grow, dh + grow);
      drawn?.push({ point: t.m.entry.point, url: t.url });
      return true;
    }
    // while it loads: a coarser level already here, magnified (nothing is downloaded)
    const ts = info.tile_size;
    for (let d = 1; d <= FALLBACK_LEVELS && t.z - d >= 0; d++) {
      const parent = this.images.peek(tileUrl(t.m.entry.tile_url, t.z - d, t.x >> d, t.y >> d));
      if (parent) {
        const k = 2 ** d;
        const sw = ts / k;
        ctx.drawImage(parent, (t.x % k) * sw, (t.y % k) * sw, sw, sw, x0, y0, dw + grow,
          dh + grow);
        break;
      }
    }
    return false;
  }

  /**
   * Draw the planned tiles through per-map-tile composites: for each overlay-grid tile in
   * `ext`, the planned mosaic tiles meeting it, clipped to it and drawn once into a canvas of
   * its own at the frame's resolution (kept while the same tiles, places and opacities are
   * drawn there and all are loaded), then that canvas is blitted.
   * @param {CanvasRenderingContext2D} ctx
   * @param {Frame} fs
   * @param {DrawEntry[]} planned  In stack order.
   * @param {Drawn[]} drawn
   * @param {boolean} stable  The resolution is the last frame's: composites may be made.
   *   While it changes (a zoom animation) a composite of the same tiles made at another
   *   resolution is drawn scaled, as map libraries draw their tiles during a zoom.
   * @param {number[]} view  The view's own extent (`fs` has it grown by the margin): at most
   *   COMPOSITES_PER_FRAME composites are made a frame, those in view first; the rest are
   *   drawn scaled or directly in view, left out in the margin, and made in later frames.
   * @param {number[]} ext  The extent to fill: the frame's, or only the view while zooming.
   * @returns {boolean}  Some composites are still to be made (draw again next frame).
   */
  drawComposited(ctx, fs, planned, drawn, stable, view, ext) {
    const grid = this.grid();
    const gz = gridZ(grid, fs.resolution);
    const [vx, vy] = this.viewOrigin(fs);
    const res = fs.resolution;
    // per entry, once a frame: its footprint, what a composite depends on, whether it is here
    const boxes = planned.map((t) => mosaicTileBounds(t.m.entry.info, t.m.shift[0],
      t.m.shift[1], t.z, t.x, t.y));
    const keys = planned.map((t) => `${t.url}@${t.m.shift[0]},${t.m.shift[1]}*${t.m.opacity}`);
    const loaded = planned.map((t) => this.images.loaded(t.url));
    /** @type {Set<number>} Entries meeting a map tile in view. */
    const used = new Set();
    const cells = gridTilesIn(grid, gz, ext).map((t) => {
      const tb = gridTileBounds(grid, t[0], t[1], t[2]);
      return { t, tb, inView: meets(tb, view) };
    }).sort((a, b) => Number(b.inView) - Number(a.inView));
    let made = 0;
    let deferred = false;
    for (const { t: [z, x, y], tb, inView } of cells) {
      /** @type {number[]} */
      const idx = [];
      for (let i = 0; i < planned.length; i++) {
        if (meets(boxes[i], tb)) {
          idx.push(i);
        }
      }
      if (!idx.length) {
        continue;
      }
      idx.forEach((i) => used.add(i));
      const r = this.worldRect(fs, tb);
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
            canvas: this.paint(fs, idx.map((i) => planned[i]), r) };
          this.composites.put(tkey, comp);
        }
      } else if (comp) {
        this.composites.use(tkey);
      }
      if (comp) {
        ctx.globalAlpha = 1;
        ctx.imageSmoothingEnabled = true;
        if (comp.res === res) {
          ctx.drawImage(comp.canvas, r[0] - vx, r[1] - vy);
        } else {
          ctx.drawImage(comp.canvas, r[0] - vx, r[1] - vy, cw, ch);
        }
      } else if (this.drawFallback(ctx, z, x, y, r, vx, vy)) {
        deferred = true; // a neighbouring level's composites for now: this one comes later
      } else if (inView || !deferred) {
        // not all loaded yet (or not made yet): the tiles directly, clipped to this map tile
        ctx.save();
        ctx.beginPath();
        ctx.rect(r[0] - vx, r[1] - vy, cw, ch);
        ctx.clip();
        for (const i of idx) {
          this.drawEntry(ctx, fs, planned[i], [vx, vy], null);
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
   * @param {Frame} fs
   * @param {DrawEntry[]} planned  In stack order (a mosaic's entries are consecutive).
   * @param {Drawn[]} drawn
   * @returns {boolean}  Some sprites are still to be made.
   */
  drawSprites(ctx, fs, planned, drawn) {
    const [vx, vy] = this.viewOrigin(fs);
    const res = fs.resolution;
    const pr = fs.pixelRatio;
    const k = pr / res;
    let made = 0;
    let more = false;
    for (let a = 0; a < planned.length;) {
      const point = planned[a].m.entry.point;
      let b = a;
      while (b < planned.length && planned[b].m.entry.point === point) {
        b++;
      }
      const group = planned.slice(a, b);
      a = b;
      const m = group[0].m;
      const key = group.map((t) => t.url).join(';');
      const [sx, sy] = m.shift;
      let sp = this.sprites.get(point);
      if (!sp || sp.key !== key || sp.res !== res || sp.pr !== pr) {
        sp = undefined;
        const loaded = group.every((t) => this.images.loaded(t.url));
        if (loaded && made < SPRITES_PER_FRAME) {
          made++;
          const info = m.entry.info;
          const bx = group.map((t) => mosaicTileBounds(info, sx, sy, t.z, t.x, t.y));
          const rect = this.worldRect(fs, [Math.min(...bx.map((q) => q[0])),
            Math.min(...bx.map((q) => q[1])), Math.max(...bx.map((q) => q[2])),
            Math.max(...bx.map((q) => q[3]))]);
          sp = { key, res, pr, rect, shift: [sx, sy], canvas: this.paint(fs, group, rect) };
          this.sprites.set(point, sp);
        } else {
          more = more || loaded;
        }
      }
      if (sp) {
        ctx.globalAlpha = m.opacity;
        ctx.drawImage(sp.canvas, sp.rect[0] + Math.round((sx - sp.shift[0]) * k) - vx,
          sp.rect[1] - Math.round((sy - sp.shift[1]) * k) - vy);
        for (const t of group) {
          drawn.push({ point, url: t.url });
        }
      } else {
        for (const t of group) {
          this.drawEntry(ctx, fs, t, [vx, vy], drawn);
        }
      }
    }
    ctx.globalAlpha = 1;
    return more;
  }

  /**
   * A canvas covering world-pixel rect `r` with `entries` drawn on it, bottom first: a
   * composite or a sprite.
   * @param {Frame} fs
   * @param {DrawEntry[]} entries  All loaded.
   * @param {number[]} r
   * @returns {HTMLCanvasElement}
   */
  paint(fs, entries, r) {
    const c = document.createElement('canvas');
    c.width = Math.max(1, r[2] - r[0]);
    c.height = Math.max(1, r[3] - r[1]);
    const ctx = /** @type {CanvasRenderingContext2D} */ (c.getContext('2d'));
    for (const t of entries) {
      this.drawEntry(ctx, fs, t, r, null);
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
  drawFallback(ctx, z, x, y, r, vx, vy) {
    const kids = [];
    for (const [i, j] of [[0, 0], [1, 0], [0, 1], [1, 1]]) {
      const c = this.composites.get(`${z + 1}/${2 * x + i}/${2 * y + j}`);
      if (!c) {
        break;
      }
      kids.push(c);
    }
    ctx.globalAlpha = 1;
    ctx.imageSmoothingEnabled = true;
    const hw = (r[2] - r[0]) / 2;
    const hh = (r[3] - r[1]) / 2;
    if (kids.length === 4) {
      kids.forEach((c, k) => {
        ctx.drawImage(c.canvas, r[0] - vx + (k % 2) * hw, r[1] - vy + (k >> 1) * hh, hw, hh);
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
}
