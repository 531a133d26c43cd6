/**
 * @module drag
 * Dragging (and nudging) a selected location: the path re-bends live with the fabric stretch
 * (paper III.B, `./fabric.js`).  Per pointer event only the two segments touching the moved
 * location are recomputed, at most once per animation frame, in place in the line geometry's
 * flat coordinates.  On drop the caller sends `POST /api/corrections`.
 */
import PointerInteraction from 'ol/interaction/Pointer.js';
import * as fabric from './fabric.js';
import { anchorsFor } from './anchors.js';

/**
 * Moves one location and re-bends its two segments of a {@link import('./traverse.js').TraverseView}.
 */
export class Rebender {
  /** @param {import('./traverse.js').TraverseView} view */
  constructor(view) {
    this.view = view;
    /** @type {number} Location being moved, or -1. */
    this.idx = -1;
    /** @type {{anchorIdx: Int32Array, anchorXY: Float64Array, moved: number} | null} */
    this.anchors = null;
    /** @type {Float64Array | null} Copy of the path before the move (for cancel). */
    this.saved = null;
    /** @type {number[] | null} Pending target, applied on the next frame. */
    this.pending = null;
    this.frame_ = 0;
    /** @type {number} Number of re-bends done (benchmarks and tests). */
    this.count = 0;
  }

  /**
   * Start moving location `idx`.
   * @param {number} idx
   */
  begin(idx) {
    const d = /** @type {import('./traverse.js').TraverseData} */ (this.view.data);
    this.idx = idx;
    this.anchors = anchorsFor(d.anchors, d.corrected, idx);
    this.saved = d.corrected.slice();
    // only the points from the previous anchor to the next one change (to the end of the
    // path, rigidly, after the last anchor): the traverse layer caches the rest
    const { anchorIdx, moved } = this.anchors;
    const lo = moved > 0 ? anchorIdx[moved - 1] : idx;
    const last = moved + 1 >= anchorIdx.length;
    this.view.path.beginLive(lo, last ? idx : anchorIdx[moved + 1], last);
  }

  /** True between begin() and end()/cancel(). */
  get active() {
    return this.idx >= 0;
  }

  /**
   * Ask for the location at (x, y); applied on the next animation frame.
   * @param {number} x
   * @param {number} y
   */
  request(x, y) {
    this.pending = [x, y];
    if (!this.frame_) {
      this.frame_ = requestAnimationFrame(() => {
        this.frame_ = 0;
        this.flush();
      });
    }
  }

  /** Apply a pending request now. */
  flush() {
    if (this.pending && this.active) {
      const [x, y] = this.pending;
      this.pending = null;
      this.moveTo(x, y);
    }
  }

  /**
   * Put the location at (x, y) and re-bend its two segments now.
   * @param {number} x
   * @param {number} y
   */
  moveTo(x, y) {
    const d = /** @type {import('./traverse.js').TraverseData} */ (this.view.data);
    const a = /** @type {{anchorIdx: Int32Array, anchorXY: Float64Array, moved: number}} */ (
      this.anchors);
    a.anchorXY[2 * a.moved] = x;
    a.anchorXY[2 * a.moved + 1] = y;
    const [lo, hi] = fabric.restretchAround(d.reported, d.corrected, a.anchorIdx, a.anchorXY,
      this.idx);
    this.count++;
    this.view.refresh(lo, hi);
  }

  /** Finish the move, keeping the new geometry; returns the final position. */
  end() {
    this.flush();
    const p = this.view.position(this.idx);
    this.stop_();
    return p;
  }

  /** Abandon the move and put the path back. */
  cancel() {
    const d = this.view.data;
    if (d && this.saved && this.saved.length === d.corrected.length) {
      d.corrected.set(this.saved);
      this.view.refresh(0, d.n);
    }
    this.stop_();
  }

  stop_() {
    if (this.frame_) {
      cancelAnimationFrame(this.frame_);
      this.frame_ = 0;
    }
    this.pending = null;
    this.idx = -1;
    this.anchors = null;
    this.saved = null;
    this.view.path.endLive();
  }
}

/**
 * The drag interaction: press on the selected diamond and drag it.
 */
export class LocationDrag extends PointerInteraction {
  /**
   * @param {import('./traverse.js').TraverseView} view
   * @param {Rebender} rebender
   * @param {(idx: number, x: number, y: number) => void} onDrop
   * @param {(dragging: boolean) => void} [onDragging]  A drag started (true) or ended (false);
   *   also dispatched as 'dragstart' / 'dragend' events.
   */
  constructor(view, rebender, onDrop, onDragging = () => {}) {
    super();
    this.tview = view;
    this.rebender = rebender;
    this.onDrop = onDrop;
    this.onDragging = onDragging;
    /** @type {number[]} Offset from the pointer to the location at the press. */
    this.offset_ = [0, 0];
    this.moved_ = false;
  }

  /**
   * @param {import('ol/MapBrowserEvent.js').default<PointerEvent>} e
   * @returns {boolean}
   */
  handleDownEvent(e) {
    const oe = /** @type {PointerEvent} */ (e.originalEvent);
    const idx = this.tview.selected;
    if (oe.button !== 0 || idx < 0 || this.tview.hit(e.coordinate) !== idx ||
        this.rebender.active) {
      return false;
    }
    const p = this.tview.position(idx);
    this.offset_ = [p[0] - e.coordinate[0], p[1] - e.coordinate[1]];
    this.moved_ = false;
    this.rebender.begin(idx);
    this.getMap()?.getTargetElement()?.classList.add('rm-dragging');
    this.onDragging(true);
    this.dispatchEvent('dragstart');
    return true;
  }

  /** @param {import('ol/MapBrowserEvent.js').default<PointerEvent>} e */
  handleDragEvent(e) {
    this.moved_ = true;
    this.rebender.request(e.coordinate[0] + this.offset_[0], e.coordinate[1] + this.offset_[1]);
  }

  /**
   * @param {import('ol/MapBrowserEvent.js').default<PointerEvent>} e
   * @returns {boolean}
   */
  handleUpEvent(e) {
    this.getMap()?.getTargetElement()?.classList.remove('rm-dragging');
    if (!this.moved_) {
      this.rebender.cancel();
    } else {
      this.rebender.request(e.coordinate[0] + this.offset_[0],
        e.coordinate[1] + this.offset_[1]);
      const idx = this.rebender.idx;
      const [x, y] = this.rebender.end();
      this.onDrop(idx, x, y);
    }
    this.onDragging(false);
    this.dispatchEvent('dragend');
    return false;
  }
}
