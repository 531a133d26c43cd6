/**
 * @module mosaics/images
 * Decoded mosaic tile images by URL, least recently used first: requested on first use
 * through `api/client.js` `getImage` (fetched and decoded off the main thread), loads no
 * longer needed cancelled, at most `capacity` kept.
 */
import * as api from '../api/client.js';

/** Decoded tile images kept by default (256 KB each at 256 px). */
export const IMAGE_CACHE = 600;

/**
 * @typedef {Object} TileImage
 * @property {ImageBitmap | null} img  Decoded once loaded.
 * @property {'loading' | 'loaded' | 'error'} state
 * @property {AbortController} ctl
 */

/**
 * @callback ImageLoader  Fetch and decode one image.
 * @param {string} url
 * @param {AbortSignal} signal
 * @returns {Promise<ImageBitmap>}
 */

/** The image cache. */
export class ImageCache {
  /**
   * @param {() => void} onChange  An image loaded or failed (redraw).
   * @param {{capacity?: number, load?: ImageLoader}} [options]  capacity (default
   *   IMAGE_CACHE); load (default `api.getImage`).
   */
  constructor(onChange, options = {}) {
    this.onChange = onChange;
    /** @type {number} */
    this.capacity = options.capacity ?? IMAGE_CACHE;
    /** @type {ImageLoader} */
    this.load = options.load ?? api.getImage;
    /** @type {Map<string, TileImage>} url -> image, least recently used first. */
    this.images = new Map();
    /** @type {Set<string>} Every URL ever asked for (tests, benchmark). */
    this.requested = new Set();
    /** Requests made (a URL evicted and needed again counts twice). */
    this.fetches = 0;
  }

  /**
   * The image of `url`, requested on first use; marks it most recently used.
   * @param {string} url
   * @returns {TileImage}
   */
  get(url) {
    const have = this.images.get(url);
    if (have) {
      this.images.delete(url); // most recently used last
      this.images.set(url, have);
      return have;
    }
    const ctl = new AbortController();
    /** @type {TileImage} */
    const tile = { img: null, state: 'loading', ctl };
    const done = (/** @type {ImageBitmap | null} */ bm) => {
      if (ctl.signal.aborted) {
        bm?.close();
        return;
      }
      tile.img = bm;
      tile.state = bm ? 'loaded' : 'error';
      this.onChange();
    };
    this.load(url, ctl.signal).then(done, (/** @type {unknown} */ err) => {
      const aborted = typeof err === 'object' && err !== null && 'name' in err &&
        err.name === 'AbortError';
      if (!aborted) {
        done(null);
      }
    });
    this.images.set(url, tile);
    this.requested.add(url);
    this.fetches++;
    return tile;
  }

  /**
   * True when `url` is loaded (requesting it on first use, as {@link get}).
   * @param {string} url
   * @returns {boolean}
   */
  loaded(url) {
    return this.get(url).state === 'loaded';
  }

  /**
   * The decoded image of `url` if it is here; never requests, does not mark it used.
   * @param {string} url
   * @returns {ImageBitmap | null}
   */
  peek(url) {
    const t = this.images.get(url);
    return t && t.state === 'loaded' ? t.img : null;
  }

  /** Images still loading. */
  get loading() {
    let n = 0;
    for (const t of this.images.values()) {
      n += t.state === 'loading' ? 1 : 0;
    }
    return n;
  }

  /**
   * Drop what is not needed now: cancel its loads, keep at most `capacity` images.
   * @param {Set<string>} needed
   */
  trim(needed) {
    for (const [url, t] of this.images) {
      if (t.state === 'loading' && !needed.has(url)) {
        t.ctl.abort();
        this.images.delete(url);
      }
    }
    let extra = this.images.size - this.capacity;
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
}
