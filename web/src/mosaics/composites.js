/**
 * @module mosaics/composites
 * Composited map tiles, least recently used first: for an overlay-grid tile "z/x/y", one
 * canvas with every planned mosaic tile meeting it drawn once at one resolution (painter.js
 * `drawComposited`).  Panning then costs a few blits a frame instead of hundreds of mosaic
 * tiles (`benchmarks/pan_fps.py`).
 */

/** Map-tile composites kept by default (each at most ~362 x 362 px): two zoom levels of a
 * view and its margin. */
export const COMPOSITES = 160;

/**
 * @typedef {Object} Composite
 * @property {string} ckey        What it shows: its mosaic tiles, their places and opacities.
 * @property {number} res         The resolution it was drawn at (metres per pixel).
 * @property {number} pr          The pixel ratio it was drawn at.
 * @property {HTMLCanvasElement} canvas
 */

/** The composite cache. */
export class CompositeCache {
  /** @param {number} [capacity=COMPOSITES] */
  constructor(capacity = COMPOSITES) {
    this.capacity = capacity;
    /** @type {Map<string, Composite>} "z/x/y" -> composite, least recently used first. */
    this.map = new Map();
  }

  /**
   * The composite of map tile `key` ("z/x/y"), if any; does not mark it used.
   * @param {string} key
   * @returns {Composite | undefined}
   */
  get(key) {
    return this.map.get(key);
  }

  /**
   * Mark `key`'s composite most recently used.
   * @param {string} key
   */
  use(key) {
    const c = this.map.get(key);
    if (c) {
      this.map.delete(key);
      this.map.set(key, c);
    }
  }

  /**
   * Keep `c` as `key`'s composite (most recently used), dropping the least recently used one
   * beyond the capacity.
   * @param {string} key
   * @param {Composite} c
   */
  put(key, c) {
    this.map.delete(key);
    this.map.set(key, c);
    if (this.map.size > this.capacity) {
      this.map.delete(/** @type {string} */ (this.map.keys().next().value));
    }
  }

  /** Composites kept. */
  get size() {
    return this.map.size;
  }

  /** Drop every composite. */
  clear() {
    this.map.clear();
  }
}
