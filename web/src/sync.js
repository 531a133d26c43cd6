/**
 * @module sync
 * Shared state with the server: the traverse version this page shows, reloading it when the
 * change stream (`GET /api/stream`) announces a newer one, and sending edits (corrections,
 * resets, undo, redo) with `base_version`.  A 409 on a stale edit shows a clear conflict
 * message and refreshes: never a silent overwrite.
 */
import * as api from './api/client.js';
import * as fabric from './fabric.js';
import { fromJson } from './traverse.js';

/**
 * The traverse after one correction event of the change stream, computed here with the fabric
 * stretch (the same as the server's) instead of reloading the whole traverse: with a team
 * editing, every page would otherwise fetch `/api/traverse` after every event.  Only for an
 * event that follows exactly the version `data` shows (`prev`), and only a move without a
 * heading or a reset; null for anything else (an undo, redo, restore, a heading: reload).
 * @param {import('./traverse.js').TraverseData} data
 * @param {Partial<import('./api/types.js').StreamVersions>} v
 * @returns {import('./traverse.js').TraverseData | null}
 */
export function applyCorrection(data, v) {
  const e = v.event;
  if (!e || v.version === undefined || v.prev === undefined || v.prev !== data.version) {
    return null;
  }
  const p = e.point;
  const move = e.kind === 'move' && Array.isArray(e.to) && e.to.length === 2 &&
    (e.heading_deg === null || e.heading_deg === undefined);
  if (!(move || e.kind === 'reset') || typeof p !== 'number' || !(p >= 0 && p < data.n)) {
    return null;
  }
  /** @type {Map<number, number[]>} */
  const changed = new Map(data.anchors);
  if (move) {
    changed.set(p, [Number(e.to?.[0]), Number(e.to?.[1])]);
  } else {
    changed.delete(p);
  }
  const idx = Array.from(changed.keys()).sort((a, b) => a - b);
  // sorted like the server's JSON
  const anchors = new Map(idx.map((i) => [i, /** @type {number[]} */ (changed.get(i))]));
  const xy = Float64Array.from(idx.flatMap((i) => /** @type {number[]} */ (anchors.get(i))));
  const rotations = new Map(data.rotations);
  rotations.delete(p); // the anchor's move now carries no heading
  return {
    ...data, version: v.version, anchors, rotations,
    corrected: fabric.stretch(data.reported, idx, xy),
  };
}

/**
 * @typedef {Object} SyncOptions
 * @property {import('./traverse.js').TraverseView} view
 * @property {import('./status.js').Messages} messages
 * @property {import('./loading.js').LoadingIndicator} loading
 * @property {() => void} [onReload]  After every reload (refresh the details panel, mosaics).
 * @property {(versions: Partial<import('./api/types.js').StreamVersions>) => void} [onStream]
 *   Every event of the change stream (its hooks read the counters they need, each optional).
 */

export class Sync {
  /** @param {SyncOptions} options */
  constructor(options) {
    this.view = options.view;
    this.messages = options.messages;
    this.loading = options.loading;
    this.onReload = options.onReload || (() => {});
    this.onStream = options.onStream || (() => {});
    /** @type {number} The version shown. */
    this.version = -1;
    /** @type {number} The traverse import version shown. */
    this.traverseVersion = -1;
    /** @type {Promise<void> | null} */
    this.reloading_ = null;
    this.again_ = false;
    /** @type {EventSource | null} */
    this.stream = null;
    /** @type {boolean} Hold reloads (during a drag) until released. */
    this.hold = false;
    this.held_ = false;
    /** Number of reloads done (tests). */
    this.reloads = 0;
    /** Number of stream events applied here without a reload (tests). */
    this.applied = 0;
    /** @type {Promise<unknown>} The edit queue. */
    this.queue_ = Promise.resolve();
  }

  /** Load the traverse now (coalescing concurrent calls). */
  async reload() {
    if (this.hold) {
      this.held_ = true;
      return;
    }
    if (this.reloading_) {
      this.again_ = true;
      return this.reloading_;
    }
    this.reloading_ = (async () => {
      this.loading.job('traverse', true);
      try {
        do {
          this.again_ = false;
          const t = await api.getTraverse();
          if (this.hold) {
            this.held_ = true;
            break;
          }
          this.version = t.version;
          this.view.setData(fromJson(t));
          this.reloads++;
          this.onReload();
        } while (this.again_);
      } catch (err) {
        this.messages.show(`Could not load the traverse: ${/** @type {Error} */ (err).message}`,
          'error');
      } finally {
        this.loading.job('traverse', false);
        this.reloading_ = null;
      }
    })();
    return this.reloading_;
  }

  /** Stop holding reloads; reload if one was asked for meanwhile. */
  release() {
    this.hold = false;
    if (this.held_) {
      this.held_ = false;
      this.reload();
    }
  }

  /** Subscribe to the change stream. */
  subscribe() {
    this.stream = api.openStream((v) => this.onEvent(v));
  }

  /**
   * One change-stream event: apply a correction that follows the shown version here
   * ({@link applyCorrection}), reload for anything else newer.
   * @param {Partial<import('./api/types.js').StreamVersions>} v
   */
  onEvent(v) {
    const tv = v.traverse_version;
    const reimported = tv !== undefined && this.traverseVersion >= 0 &&
      tv !== this.traverseVersion;
    if (tv !== undefined) {
      this.traverseVersion = tv;
    }
    if ((v.version !== undefined && v.version > this.version) || reimported) {
      const data = this.view.data;
      const next = !reimported && !this.hold && !this.reloading_ && data &&
        data.version === this.version ? applyCorrection(data, v) : null;
      if (next) {
        this.version = next.version;
        this.view.setData(next);
        this.applied++;
        this.onReload();
      } else {
        this.reload();
      }
    }
    this.onStream(v);
  }

  /**
   * Send an edit; on success show it, on 409 say so and refresh.
   * @param {string} what  Description for messages ("the correction of location 12").
   * @param {(base: number) => Promise<{version: number}>} send
   * @returns {Promise<boolean>} True when the server took it.
   */
  edit(what, send) {
    // one edit at a time, each based on the version the previous one produced
    const run = this.queue_.then(() => this.edit_(what, send));
    this.queue_ = run.catch(() => {});
    return run;
  }

  /**
   * @param {string} what
   * @param {(base: number) => Promise<{version: number}>} send
   * @returns {Promise<boolean>}
   */
  async edit_(what, send) {
    const base = this.version;
    try {
      const r = await send(base);
      this.version = Math.max(this.version, r.version);
      this.messages.clear();
      await this.reload();
      return true;
    } catch (err) {
      const e = /** @type {api.ApiError} */ (err);
      if (e instanceof api.ApiError && e.conflict) {
        const now = e.body.current_version;
        if (now !== undefined && now !== base) {
          this.messages.show(
            `Conflict: someone else corrected the traverse (now version ${now}, you had ` +
            `${base}) — refreshed; ${what} was not applied. Check the path and try again.`,
            'conflict');
        } else {
          this.messages.show(`${capital(what)} was not applied: ${e.message}`, 'conflict', 6000);
        }
      } else {
        this.messages.show(`${capital(what)} failed: ${e.message}`, 'error');
      }
      await this.reload();
      return false;
    }
  }
}

/**
 * @param {string} s
 * @returns {string}
 */
function capital(s) {
  return s.charAt(0).toUpperCase() + s.slice(1);
}
