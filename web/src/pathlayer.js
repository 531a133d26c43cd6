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
 */
import Layer from 'ol/layer/Layer.js';
import { strokePath, drawDiamonds, DIAMOND, SELECTED } from './pathtrace.js';

export { tracePath } from './pathtrace.js';

/** The traverse line, its diamonds and the selected one: a custom layer with its own canvas. */
export class PathLayer {
  /**
   * @param {{zIndex: number, properties?: Object<string, any>,
   *   diamondMaxResolution?: number}} options  Diamonds show at resolutions below
   *   `diamondMaxResolution`.
   */
  constructor({ zIndex, properties, diamondMaxResolution = Infinity }) {
    /** @type {Float64Array} The path, interleaved (a view of the traverse data). */
    this.flat = new Float64Array(0);
    this.n = 0;
    /** @type {Int32Array} Points drawn as diamonds. */
    this.diamonds = new Int32Array(0);
    this.diamondMaxResolution = diamondMaxResolution;
    /** Selected point (its diamond is drawn larger, in yellow), or -1. */
    this.selected = -1;
    /** Vertices (per stroke) and diamonds drawn in the last frame (tests, benchmarks). */
    this.drawnVertices = 0;
    this.drawnDiamonds = 0;
    this.canvas = document.createElement('canvas');
    Object.assign(this.canvas.style, { position: 'absolute', left: '0', top: '0',
      width: '100%', height: '100%', pointerEvents: 'none' });
    // a class of its own: the layers above start their own canvas instead of drawing into it
    this.container = document.createElement('div');
    this.container.className = 'rm-path-layer';
    Object.assign(this.container.style, { position: 'absolute', width: '100%', height: '100%',
      pointerEvents: 'none' });
    this.container.appendChild(this.canvas);
    this.layer = new Layer({
      render: /** @type {any} */ ((/** @type {any} */ fs) => this.render_(fs)),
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
   */
  setPath(flat, n, diamonds = new Int32Array(0)) {
    this.flat = flat;
    this.n = n;
    this.diamonds = diamonds;
    this.changed();
  }

  /** The path's coordinates changed in place: draw again on the next frame. */
  changed() {
    this.layer.changed();
  }

  /**
   * Select a point (-1: none).
   * @param {number} idx
   */
  select(idx) {
    this.selected = idx;
    this.layer.changed();
  }

  /**
   * @param {import('ol/Map.js').FrameState} fs
   * @returns {HTMLElement}
   */
  render_(fs) {
    const pr = fs.pixelRatio;
    const w = Math.round(fs.size[0] * pr);
    const h = Math.round(fs.size[1] * pr);
    const tf = fs.coordinateToPixelTransform;
    const canvas = this.canvas;
    if (canvas.width !== w || canvas.height !== h) {
      canvas.width = w;
      canvas.height = h;
    }
    const ctx = /** @type {CanvasRenderingContext2D} */ (canvas.getContext('2d'));
    this.drawnVertices = strokePath(ctx, this.flat, this.n, tf, pr, w, h);
    this.drawnDiamonds = fs.viewState.resolution < this.diamondMaxResolution
      ? drawDiamonds(ctx, this.flat, this.diamonds, tf, pr, w, h, DIAMOND) : 0;
    if (this.selected >= 0 && this.selected < this.n) {
      drawDiamonds(ctx, this.flat, [this.selected], tf, pr, w, h, SELECTED);
    }
    return this.container;
  }
}
