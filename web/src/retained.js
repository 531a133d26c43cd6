/**
 * @module retained
 * Pan and zoom a layer's last picture instead of drawing it again (issue 5: the dense area
 * pans as smoothly as one mosaic).
 *
 * A layer drawn by our own code (the mosaics, the traverse line) keeps its canvas MARGIN CSS
 * pixels larger than the view on every side.  While nothing it shows changed (its revision)
 * and the view only moved, or zoomed within an animation, the canvas is moved by a CSS
 * transform and not drawn at all: the compositor moves the bitmap, the main thread neither
 * rasterises nor uploads it.  This is what OpenLayers does for its vector layers
 * (`updateWhileAnimating` / `updateWhileInteracting` false, their default), applied to the
 * canvas layers of this page.
 *
 * Maths.  A picture drawn with view centre `c0` and resolution `r0` onto a canvas whose CSS
 * box starts `m` pixels left of and above the view shows world point `p` at canvas pixel
 * `q = (p - c0) / r0 * (1, -1) + size / 2 + m`.  In a later frame (`c`, `r`) the point belongs
 * at view pixel `(p - c) / r * (1, -1) + size / 2`; with `s = r0 / r` that is the canvas pixel
 * `q` mapped by `v = -m + t + s q` with `t = (1 - s)(size / 2 + m) + (c0 - c) / r * (1, -1)`:
 * a CSS `translate(t) scale(s)` about the canvas's own top-left corner, which sits at
 * `(-m, -m)`.  When `s = 1` the shift is `t = (c0 - c) / r * (1, -1)`.  The picture may be
 * reused while it still covers the view: the canvas's edges `-m + t` and
 * `-m + t + s (size + 2 m)` lie outside `[0, size]` (see {@link retainedTransform}).
 */

/** @typedef {import('ol/Map.js').FrameState} FrameState */

/** Extra CSS pixels drawn on each side of the view. */
export const MARGIN = 256;
/** OpenLayers `ViewHint`: ANIMATING = 0, INTERACTING = 1. */
const ANIMATING = 0;
const INTERACTING = 1;

/**
 * @typedef {Object} Drawn  What a retained picture was drawn for.
 * @property {number} rev   The layer's revision.
 * @property {number} cx    View centre, world units.
 * @property {number} cy
 * @property {number} res   Resolution (world units per CSS pixel).
 * @property {number} rot   Rotation.
 * @property {number} w     View size, CSS pixels.
 * @property {number} h
 * @property {number} pr    Pixel ratio.
 * @property {number} m     Margin drawn, CSS pixels.
 * @property {number} [box] Margin of the canvas (default `m`): more than `m` when only the
 *   view was filled.
 */

/**
 * How to show a picture drawn for `d` in the frame (`c`, `r`, ...), or null when it must be
 * drawn again: something it shows changed (`rev`), the rotation, size or pixel ratio
 * changed, it no longer covers the view, or its scale changed while neither animating nor
 * interacting (a zoom that ended is drawn sharp).  Translations are rounded to whole
 * device pixels; when not moving (`moving` false) an offset that is not whole is drawn again.
 * @param {Drawn | null} d
 * @param {{rev: number, cx: number, cy: number, res: number, rot: number, w: number,
 *   h: number, pr: number, moving: boolean, partial?: boolean}} f  `partial`: while zooming
 *   the picture may leave the view's edges empty (it is drawn again when the zoom ends).
 * @returns {{s: number, tx: number, ty: number} | null}  CSS `translate(tx, ty) scale(s)`.
 */
export function retainedTransform(d, f) {
  if (!d || d.rev !== f.rev || d.rot !== f.rot || d.w !== f.w || d.h !== f.h
    || d.pr !== f.pr || f.rot !== 0) {
    return null;
  }
  const s = d.res / f.res;
  const dx = (d.cx - f.cx) / f.res;
  const dy = (f.cy - d.cy) / f.res;
  if (Math.abs(s - 1) < 1e-12) {
    const kx = Math.round(dx * f.pr);
    const ky = Math.round(dy * f.pr);
    if (!f.moving && (Math.abs(kx - dx * f.pr) > 1e-3 || Math.abs(ky - dy * f.pr) > 1e-3)) {
      return null;
    }
    const tx = kx / f.pr + 0; // never -0
    const ty = ky / f.pr + 0;
    return Math.abs(tx) <= d.m && Math.abs(ty) <= d.m ? { s: 1, tx, ty } : null;
  }
  if (!f.moving) {
    return null;
  }
  const b = d.box ?? d.m;
  const tx = (1 - s) * (d.w / 2 + b) + dx;
  const ty = (1 - s) * (d.h / 2 + b) + dy;
  // the drawn part, [-m, size + m] before the transform, after it
  const x0 = -b + tx + s * (b - d.m);
  const y0 = -b + ty + s * (b - d.m);
  const x1 = x0 + s * (d.w + 2 * d.m);
  const y1 = y0 + s * (d.h + 2 * d.m);
  return f.partial || (x0 <= 0 && y0 <= 0 && x1 >= f.w && y1 >= f.h) ? { s, tx, ty } : null;
}

/** A canvas drawn with a margin and reused under a CSS transform while it may be. */
export class Retained {
  /**
   * @param {HTMLCanvasElement} canvas  Absolutely positioned in its layer's container.
   * @param {{margin?: number, partial?: boolean}} [options]  `margin`: CSS pixels;
   *   `partial`: reuse the picture through a zoom even when it no longer covers the view
   *   (what OpenLayers' vector layers do; for layers too costly to draw on every frame).
   */
  constructor(canvas, { margin = MARGIN, partial = false } = {}) {
    this.canvas = canvas;
    this.margin = margin;
    this.partial = partial;
    /** @type {Drawn | null} */
    this.drawn = null;
    /** Frames shown by a transform, frames drawn (tests, benchmarks). */
    this.reused = 0;
    this.redrawn = 0;
    /** The transform shown now. */
    this.shown = { s: 1, tx: 0, ty: 0, m: 0, pr: 1 };
    /** @type {HTMLElement | null} The layer's element holding the canvas ({@link forLayer}). */
    this.container = null;
  }

  /**
   * A canvas for a custom OpenLayers layer, in a container of its own class (OpenLayers lets
   * a layer draw into the previous layer's container only when the class names match, so
   * the layers above start their own canvas instead of drawing into this one), and its
   * Retained.  The layer's render returns `container`.
   * @param {string} containerClass
   * @param {string} [canvasClass]
   * @param {{margin?: number, partial?: boolean}} [options]  As the constructor's.
   * @returns {Retained}
   */
  static forLayer(containerClass, canvasClass = '', options = {}) {
    const canvas = document.createElement('canvas');
    canvas.className = canvasClass;
    Object.assign(canvas.style, { position: 'absolute', left: '0', top: '0', width: '100%',
      height: '100%', pointerEvents: 'none' });
    const container = document.createElement('div');
    container.className = containerClass;
    Object.assign(container.style, { position: 'absolute', width: '100%', height: '100%',
      pointerEvents: 'none' });
    container.appendChild(canvas);
    const r = new Retained(canvas, options);
    r.container = container;
    return r;
  }

  /**
   * The canvas pixel (device pixels) under view pixel `v` (CSS pixels from the view's
   * top-left), as the canvas is shown now: `q = (v + m - t) / s`, times the pixel ratio.
   * @param {number[]} v
   * @returns {number[]}
   */
  pixel(v) {
    const { s, tx, ty, m, pr } = this.shown;
    return [((v[0] + m - tx) / s) * pr, ((v[1] + m - ty) / s) * pr];
  }

  /**
   * The frame's numbers.
   * @param {FrameState} fs
   * @param {number} rev
   */
  frame_(fs, rev) {
    const vs = fs.viewState;
    const hints = fs.viewHints || [];
    return { rev, cx: vs.center[0], cy: vs.center[1], res: vs.resolution, rot: vs.rotation,
      w: fs.size[0], h: fs.size[1], pr: fs.pixelRatio,
      moving: !!(hints[ANIMATING] || hints[INTERACTING]), partial: this.partial };
  }

  /**
   * Show the last picture for this frame if it may be (see {@link retainedTransform}).
   * @param {FrameState} fs
   * @param {number} rev  The layer's revision: anything it draws changed since.
   * @returns {boolean}  True: nothing to draw.
   */
  reuse(fs, rev) {
    const t = retainedTransform(this.drawn, this.frame_(fs, rev));
    if (!t) {
      return false;
    }
    this.shown = { ...t, m: this.margin, pr: fs.pixelRatio };
    this.canvas.style.transform = t.s === 1 ? `translate(${t.tx}px, ${t.ty}px)`
      : `translate(${t.tx}px, ${t.ty}px) scale(${t.s})`;
    this.reused++;
    return true;
  }

  /**
   * Size the canvas to the view plus `m` CSS pixels each side, place it `m` pixels up and
   * left of the view, untransformed, and clear it.
   * @param {FrameState} fs
   * @param {number} m
   * @returns {{ctx: CanvasRenderingContext2D, w: number, h: number}}  w, h: device pixels.
   */
  prepare_(fs, m) {
    const pr = fs.pixelRatio;
    const cw = fs.size[0] + 2 * m;
    const ch = fs.size[1] + 2 * m;
    const w = Math.round(cw * pr);
    const h = Math.round(ch * pr);
    const c = this.canvas;
    if (c.width !== w || c.height !== h) {
      c.width = w;
      c.height = h;
    }
    Object.assign(c.style, { left: `${-m}px`, top: `${-m}px`, width: `${cw}px`,
      height: `${ch}px`, transform: '', transformOrigin: '0 0' });
    this.shown = { s: 1, tx: 0, ty: 0, m, pr };
    const ctx = /** @type {CanvasRenderingContext2D} */ (c.getContext('2d'));
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, w, h);
    return { ctx, w, h };
  }

  /**
   * Prepare a new picture: the canvas is resized to the view plus the margin and cleared;
   * returns the frame state to draw it with (extent and size grown by the margin, the
   * coordinate-to-pixel transform shifted by it).
   * @param {FrameState} fs
   * @param {number} rev
   * @param {boolean} [full]  False: the caller fills only the view (the margin stays empty,
   *   so the picture is not moved by pans; zooms may still scale it).
   * @returns {{fs: FrameState, ctx: CanvasRenderingContext2D, w: number, h: number}}  w, h: device
   *   pixels of the canvas.
   */
  begin(fs, rev, full = true) {
    const m = this.margin;
    const res = fs.viewState.resolution;
    const { ctx, w, h } = this.prepare_(fs, m);
    const e = /** @type {number[]} */ (fs.extent);
    const tf = fs.coordinateToPixelTransform;
    /** @type {FrameState} */
    const grown = { ...fs, size: [fs.size[0] + 2 * m, fs.size[1] + 2 * m],
      extent: [e[0] - m * res, e[1] - m * res, e[2] + m * res, e[3] + m * res],
      coordinateToPixelTransform: [tf[0], tf[1], tf[2], tf[3], tf[4] + m, tf[5] + m] };
    const f = this.frame_(fs, rev);
    this.drawn = { rev, cx: f.cx, cy: f.cy, res: f.res, rot: f.rot, w: f.w, h: f.h, pr: f.pr,
      m: full ? m : 0, box: m };
    this.redrawn++;
    return { fs: grown, ctx, w, h };
  }

  /**
   * Use the canvas at the view's own size (no margin, no reuse), cleared, for a frame drawn
   * otherwise.
   * @param {FrameState} fs
   * @returns {{ctx: CanvasRenderingContext2D, w: number, h: number}}
   */
  plain(fs) {
    this.drawn = null;
    return this.prepare_(fs, 0);
  }
}
