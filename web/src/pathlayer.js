/**
 * @module pathlayer
 * The traverse drawn straight from its coordinate buffer (paper II: the rover's path as a
 * white line, a diamond at each location with 3+ stereo pairs; III.B: it re-bends live while
 * a location is dragged), on one canvas of its own.
 *
 * OpenLayers vector layers would re-index and re-build every changed piece of a 50,000-point
 * path on each drag frame, stroke whole pieces far outside the view and draw every diamond;
 * this layer instead walks the flat `Float64Array` per stroke (a few tenths of a millisecond),
 * keeps only the segments that can touch the canvas, thins the vertices to half a pixel
 * ({@link tracePath}), strokes the result twice (a dark halo, then the white line), then fills
 * the diamonds in view as one path.  Measured on the `--long` demo at 100 %
 * (benchmarks/drag_fps.py --trace): 2,978 vertices in view drawn as 296, the canvas raster
 * from 18 ms to about 5 ms a frame.  A drawing worker (OffscreenCanvas) was tried as well: on
 * two cores it was no faster (58-60 fps against 59-60) and made the line lag the map by a
 * frame, so the line is drawn here.
 *
 * While a location is dragged ({@link PathLayer#beginLive}, from drag.js) only the points
 * from the previous anchor to the next one change; the rest of the path (and its diamonds) is
 * drawn once into a cached canvas, and after the last anchor the rigidly moving tail into a
 * second one that is blitted at the tail's offset.  With one anchor (the benchmark's worst
 * case: half the path bends, half slides) the drag at 5 % zoom went from 30 to 41 fps.
 */
import Layer from 'ol/layer/Layer.js';
import { strokePath, drawDiamonds, DIAMOND, SELECTED } from './pathtrace.js';
import { Retained } from './retained.js';
import { thinByCell } from './geometry.js';

/**
 * Diamonds closer than this on screen are thinned (CSS px: a diamond's width plus a gap), so
 * that Spirit's 8,804 drive ends stay legible at 5 %; the selected location and the corrected
 * ones are kept first ({@link thinByCell}), and the selected one is drawn on top always.
 */
export const THIN_PX = 16;

/** Pixels the rigid tail's cached canvas extends past the view on each side (CSS px). */
const TAIL_MARGIN = 400;

/** The traverse line, its diamonds and the selected one: a custom layer with its own canvas. */
export class PathLayer {
  /**
   * @param {{zIndex: number, properties?: Object<string, unknown>,
   *   diamondMaxResolution?: number,
   *   lineStyles?: ReadonlyArray<{color: string, width: number, dash?: number[]}>,
   *   thinPx?: number}} options  Diamonds show at resolutions below `diamondMaxResolution`,
   *   thinned to one per `thinPx` CSS pixels (0: all); `lineStyles` replaces the traverse's
   *   halo and white line (the reference path).
   */
  constructor({
    zIndex, properties, diamondMaxResolution = Infinity, lineStyles, thinPx = THIN_PX,
  }) {
    /** @type {Float64Array} The path, interleaved (a view of the traverse data). */
    this.flat = new Float64Array(0);
    this.n = 0;
    /** @type {Int32Array} Points drawn as diamonds (before thinning). */
    this.diamonds = new Int32Array(0);
    /** @type {ArrayLike<number>} Points that keep their diamond first when thinning. */
    this.priority = [];
    this.thinPx = thinPx;
    this.lineStyles = lineStyles;
    /** @type {{key: string, shown: Int32Array} | null} The thinned diamonds for one zoom. */
    this.thinned = null;
    /** Whether the diamonds are drawn (the layers panel's "Locations"), and how opaque. */
    this.showDiamonds = true;
    this.diamondOpacity = 1;
    this.diamondMaxResolution = diamondMaxResolution;
    /** Selected point (its diamond is drawn larger, in yellow), or -1. */
    this.selected = -1;
    /** @type {{lo: number, hi: number, tail: boolean, cache: {view: string,
     *   still: HTMLCanvasElement, moving: HTMLCanvasElement | null, x: number, y: number}
     *   | null} | null} A drag's ranges. */
    this.live = null;
    /** Vertices (per stroke) and diamonds drawn in the last frame (tests, benchmarks). */
    this.drawnVertices = 0;
    this.drawnDiamonds = 0;
    /** Pans and zooms move the last picture while the path is unchanged (retained.js). */
    this.retained = Retained.forLayer('rm-path-layer');
    this.container = /** @type {HTMLElement} */ (this.retained.container);
    /** Revision: bumped by every change to what is drawn. */
    this.rev = 0;
    this.layer = new Layer({
      render: (fs) => this.render_(fs),
      zIndex,
      properties,
    });
  }

  /**
   * Draw this path (the buffer is read on every frame, so in-place edits show after
   * {@link changed}).
   * @param {Float64Array} flat
   * @param {number} n
   * @param {Int32Array} [diamonds]  Points drawn as diamonds.
   * @param {ArrayLike<number>} [priority]  Points that keep their diamond when thinning.
   */
  setPath(flat, n, diamonds = new Int32Array(0), priority = []) {
    this.flat = flat;
    this.n = n;
    this.diamonds = diamonds;
    this.priority = priority;
    this.thinned = null;
    this.changed();
  }

  /**
   * The diamonds drawn at `resolution` (metres per CSS pixel): {@link diamonds} thinned to one
   * per {@link thinPx} pixels.  Kept while the zoom is unchanged, and during a drag (the
   * dragged location's neighbours do not pop in and out); recomputed after it.
   * @param {number} resolution
   * @returns {Int32Array}
   */
  shownDiamonds(resolution) {
    const key = `${resolution}`;
    if (this.thinned && (this.thinned.key === key || this.live)) {
      return this.thinned.shown;
    }
    const first = this.selected >= 0 ? [this.selected, ...Array.from(this.priority)]
      : this.priority;
    const shown = this.thinPx > 0
      ? thinByCell(this.flat, this.diamonds, this.thinPx * resolution, first) : this.diamonds;
    this.thinned = { key, shown };
    return shown;
  }

  /** The path's coordinates changed in place: draw again on the next frame. */
  changed() {
    this.rev++;
    this.layer.changed();
  }

  /**
   * Select a point (-1: none).
   * @param {number} idx
   */
  select(idx) {
    this.selected = idx;
    this.thinned = null;
    this.changed();
  }

  /**
   * A drag starts: points [lo, hi] will change every frame and, when `tail`, the points after
   * `hi` move rigidly with point `hi` (it is the last anchor); the rest is drawn once into a
   * cached canvas and blitted (see render_).  Points outside the changing range must not
   * move until {@link endLive}.
   * @param {number} lo
   * @param {number} hi
   * @param {boolean} tail
   */
  beginLive(lo, hi, tail) {
    this.live = { lo, hi, tail, cache: null };
    this.rev++;
  }

  /** The drag ended: draw everything again. */
  endLive() {
    this.live = null;
    this.thinned = null;
    this.changed();
  }

  /**
   * Diamonds whose point index is in [lo, hi] (the diamonds are sorted).
   * @param {number} lo
   * @param {number} hi
   * @param {Int32Array} [d]  The diamonds (default: all, before thinning).
   * @returns {Int32Array}
   */
  diamondsIn(lo, hi, d = this.diamonds) {
    const first = (/** @type {number} */ v) => {
      let a = 0;
      let b = d.length;
      while (a < b) {
        const m = (a + b) >> 1;
        if (d[m] < v) {
          a = m + 1;
        } else {
          b = m;
        }
      }
      return a;
    };
    return d.subarray(first(lo), first(hi + 1));
  }

  /**
   * Stroke points [lo, hi] and their diamonds on `ctx` (not cleared).
   * @param {CanvasRenderingContext2D} ctx
   * @param {import('ol/Map.js').FrameState} fs
   * @param {number} lo
   * @param {number} hi
   * @param {number} w
   * @param {number} h
   * @param {ArrayLike<number>} tf
   */
  drawRange_(ctx, fs, lo, hi, w, h, tf) {
    const pr = fs.pixelRatio;
    if (hi > lo) {
      strokePath(ctx, this.flat.subarray(2 * lo, 2 * (hi + 1)), hi - lo + 1, tf, pr, w, h,
        false, this.lineStyles);
    }
    const res = fs.viewState.resolution;
    if (this.showDiamonds && res < this.diamondMaxResolution) {
      ctx.globalAlpha = this.diamondOpacity;
      drawDiamonds(ctx, this.flat, this.diamondsIn(lo, hi, this.shownDiamonds(res)), tf, pr, w,
        h, DIAMOND);
      ctx.globalAlpha = 1;
    }
  }

  /**
   * A live frame from the caches: the static parts blitted, the rigid tail blitted at its
   * offset, the changing range stroked; the caches are made again when the view changed or
   * the tail slid past its margin.
   * @param {CanvasRenderingContext2D} ctx
   * @param {import('ol/Map.js').FrameState} fs
   * @param {number} w
   * @param {number} h
   */
  renderLive_(ctx, fs, w, h) {
    const live = /** @type {NonNullable<PathLayer['live']>} */ (this.live);
    const vs = fs.viewState;
    const tf = fs.coordinateToPixelTransform;
    const pr = fs.pixelRatio;
    const view = `${vs.center[0]},${vs.center[1]},${vs.resolution},${w},${h},${pr}`;
    const { lo, hi, tail } = live;
    if (!live.cache || live.cache.view !== view) {
      const make = (/** @type {number} */ cw, /** @type {number} */ ch) => {
        const c = document.createElement('canvas');
        c.width = cw;
        c.height = ch;
        return c;
      };
      const still = make(w, h);
      const sctx = /** @type {CanvasRenderingContext2D} */ (still.getContext('2d'));
      this.drawRange_(sctx, fs, 0, lo, w, h, tf);
      if (!tail) {
        this.drawRange_(sctx, fs, hi, this.n - 1, w, h, tf);
      }
      /** @type {HTMLCanvasElement | null} */
      let moving = null;
      if (tail) {
        // the tail on a canvas TAIL_MARGIN larger each side, so it can slide
        const m = TAIL_MARGIN * pr;
        moving = make(w + 2 * m, h + 2 * m);
        const tctx = /** @type {CanvasRenderingContext2D} */ (moving.getContext('2d'));
        const t2 = [tf[0], tf[1], tf[2], tf[3], tf[4] + m / pr, tf[5] + m / pr];
        this.drawRange_(tctx, fs, hi, this.n - 1, w + 2 * m, h + 2 * m, t2);
      }
      live.cache = { view, still, moving, x: this.flat[2 * hi], y: this.flat[2 * hi + 1] };
    }
    const c = live.cache;
    ctx.clearRect(0, 0, w, h);
    ctx.drawImage(c.still, 0, 0);
    if (tail) {
      // the tail moved with point hi since the cache was made
      const ex = this.flat[2 * hi] - c.x;
      const ey = this.flat[2 * hi + 1] - c.y;
      const dx = (ex * tf[0] + ey * tf[2]) * pr;
      const dy = (ex * tf[1] + ey * tf[3]) * pr;
      const m = TAIL_MARGIN * pr;
      if (Math.abs(dx) > m || Math.abs(dy) > m) {
        live.cache = null; // slid past its margin: make it again
        this.renderLive_(ctx, fs, w, h);
        return;
      }
      ctx.drawImage(/** @type {HTMLCanvasElement} */ (c.moving), Math.round(dx) - m,
        Math.round(dy) - m); // made with the cache whenever there is a tail
    }
    this.drawRange_(ctx, fs, lo, hi, w, h, tf);
  }

  /**
   * @param {import('ol/Map.js').FrameState} fs
   * @returns {HTMLElement}
   */
  render_(fs) {
    if (this.live) {
      const { ctx, w, h } = this.retained.plain(fs);
      this.renderLive_(ctx, fs, w, h);
      this.drawSelected_(ctx, fs, w, h);
      return this.container;
    }
    if (this.retained.reuse(fs, this.rev)) {
      return this.container;
    }
    // drawn with a margin round the view, so that pans and zooms can move it (retained.js)
    const { fs: g, ctx, w, h } = this.retained.begin(fs, this.rev);
    const tf = g.coordinateToPixelTransform;
    const pr = g.pixelRatio;
    this.drawnVertices = strokePath(ctx, this.flat, this.n, tf, pr, w, h, true, this.lineStyles);
    const res = g.viewState.resolution;
    ctx.globalAlpha = this.diamondOpacity;
    this.drawnDiamonds = this.showDiamonds && res < this.diamondMaxResolution
      ? drawDiamonds(ctx, this.flat, this.shownDiamonds(res), tf, pr, w, h, DIAMOND) : 0;
    ctx.globalAlpha = 1;
    this.drawSelected_(ctx, g, w, h);
    return this.container;
  }

  /**
   * The selected point's diamond, on top.
   * @param {CanvasRenderingContext2D} ctx
   * @param {import('ol/Map.js').FrameState} fs
   * @param {number} w
   * @param {number} h
   */
  drawSelected_(ctx, fs, w, h) {
    if (this.selected >= 0 && this.selected < this.n) {
      drawDiamonds(ctx, this.flat, [this.selected], fs.coordinateToPixelTransform,
        fs.pixelRatio, w, h, SELECTED);
    }
  }
}
