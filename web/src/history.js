/**
 * @module history
 * Undo/redo shortcuts and the arrow-key nudge buffer.  Pure (timers are injected) so that
 * `node --test` can drive them; the map wires them to the DOM and to api/client.js.
 *
 * The undo log itself lives on the server (`POST /api/undo`, `/api/redo`): every page shares
 * it.  The client only decides *what* a key press means and *when* to send a nudge.
 */

/** Nudge step in metres without and with Shift (paper II: corrections to the nearest cm). */
export const NUDGE_STEP = 0.01;
export const NUDGE_STEP_SHIFT = 0.1;
/** Milliseconds of quiet after the last arrow key before a nudge is sent as a correction. */
export const NUDGE_DEBOUNCE_MS = 300;

/**
 * @typedef {{key: string, ctrlKey?: boolean, metaKey?: boolean, shiftKey?: boolean,
 *   altKey?: boolean}} KeyLike
 */

/**
 * What a key press asks for: "undo" (Ctrl/Cmd+Z), "redo" (Ctrl/Cmd+Shift+Z, Ctrl+Y) or null.
 * @param {KeyLike} e
 * @returns {'undo' | 'redo' | null}
 */
export function shortcut(e) {
  if (!(e.ctrlKey || e.metaKey) || e.altKey) {
    return null;
  }
  const k = e.key.toLowerCase();
  if (k === 'z') {
    return e.shiftKey ? 'redo' : 'undo';
  }
  if (k === 'y' && !e.shiftKey) {
    return 'redo';
  }
  return null;
}

/**
 * The site-metre offset [dx, dy] an arrow key asks for, or null for other keys.
 * @param {KeyLike} e
 * @returns {[number, number] | null}
 */
export function nudgeOffset(e) {
  if (e.ctrlKey || e.metaKey || e.altKey) {
    return null;
  }
  const s = e.shiftKey ? NUDGE_STEP_SHIFT : NUDGE_STEP;
  switch (e.key) {
    case 'ArrowLeft':
      return [-s, 0];
    case 'ArrowRight':
      return [s, 0];
    case 'ArrowUp':
      return [0, s];
    case 'ArrowDown':
      return [0, -s];
    default:
      return null;
  }
}

/**
 * Collects arrow-key nudges of one location and sends one correction after
 * {@link NUDGE_DEBOUNCE_MS} of quiet.
 *
 * The summed offset is rounded to 0.1 mm so that 1 cm steps do not accumulate float noise;
 * the position is the burst's start plus that offset.
 */
export class NudgeBuffer {
  /**
   * @param {(point: number, x: number, y: number) => void} send  Called once per burst.
   * @param {{delay?: number, setTimeout?: typeof setTimeout,
   *   clearTimeout?: typeof clearTimeout}} [options]  `delay` defaults to NUDGE_DEBOUNCE_MS.
   */
  constructor(send, options = {}) {
    this.send_ = send;
    this.delay_ = options.delay ?? NUDGE_DEBOUNCE_MS;
    this.setTimeout_ = options.setTimeout ?? globalThis.setTimeout.bind(globalThis);
    this.clearTimeout_ = options.clearTimeout ?? globalThis.clearTimeout.bind(globalThis);
    /** @type {number | null} */
    this.point = null;
    /** @type {[number, number] | null} Position the burst started from. */
    this.start = null;
    /** @type {[number, number] | null} Position after the nudges so far. */
    this.current = null;
    /** @type {[number, number]} Sum of the nudges so far, rounded to 0.1 mm. */
    this.offset = [0, 0];
    /** @type {ReturnType<typeof setTimeout> | null} */
    this.timer_ = null;
  }

  /**
   * Add one nudge.  A nudge of another point first flushes the pending one.
   * @param {number} point     Traverse index.
   * @param {[number, number]} from  The point's position now (used when a burst starts).
   * @param {[number, number]} offset  [dx, dy] metres.
   * @returns {[number, number]} The new position.
   */
  nudge(point, from, offset) {
    if (this.point !== null && this.point !== point) {
      this.flush();
    }
    if (this.point === null || this.current === null) {
      this.point = point;
      this.start = [from[0], from[1]];
      this.current = [from[0], from[1]];
      this.offset = [0, 0];
    }
    const start = /** @type {[number, number]} */ (this.start);
    this.offset = [round4(this.offset[0] + offset[0]), round4(this.offset[1] + offset[1])];
    this.current = [start[0] + this.offset[0], start[1] + this.offset[1]];
    if (this.timer_ !== null) {
      this.clearTimeout_(this.timer_);
    }
    this.timer_ = this.setTimeout_(() => this.flush(), this.delay_);
    return this.current;
  }

  /** True while nudges wait to be sent. */
  get pending() {
    return this.point !== null;
  }

  /** Send the pending nudge now (no-op when none). */
  flush() {
    if (this.timer_ !== null) {
      this.clearTimeout_(this.timer_);
      this.timer_ = null;
    }
    if (this.point === null || this.current === null) {
      return;
    }
    const [p, c] = [this.point, this.current];
    this.cancel();
    this.send_(p, c[0], c[1]);
  }

  /** Drop the pending nudge without sending it. */
  cancel() {
    if (this.timer_ !== null) {
      this.clearTimeout_(this.timer_);
      this.timer_ = null;
    }
    this.point = null;
    this.start = null;
    this.current = null;
  }
}

/**
 * @param {number} v
 * @returns {number} v rounded to 1e-4.
 */
function round4(v) {
  return Math.round(v * 1e4) / 1e4;
}
