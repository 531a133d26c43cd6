/**
 * @module status
 * The status bar: the pointer position both ways (site metres and lon/lat) and messages
 * (errors, conflicts, confirmations).
 */
import { siteToLonLat } from './coords.js';
import { formatSite, formatLonLat } from './format.js';

/**
 * Show the pointer position in `element` as the pointer moves over the map.
 * @param {import('ol/Map.js').default} map
 * @param {import('./coords.js').Frame} frame
 * @param {HTMLElement} element
 */
export function pointerReadout(map, frame, element) {
  map.on('pointermove', (e) => {
    const [x, y] = e.coordinate;
    const [lon, lat] = siteToLonLat(frame, x, y);
    element.textContent = `${formatSite(x, y)} | ${formatLonLat(lon, lat)}`;
  });
  map.getViewport()?.addEventListener('pointerleave', () => {
    element.textContent = '';
  });
}

/** The message line of the status bar. */
export class Messages {
  /** @param {HTMLElement} element */
  constructor(element) {
    this.element = element;
    /** @type {ReturnType<typeof setTimeout> | undefined} */
    this.timer_ = undefined;
  }

  /**
   * @param {string} text
   * @param {'info' | 'error' | 'conflict'} [kind='info']
   * @param {number} [ms=0]  Clear after this long (0: keep).
   */
  show(text, kind = 'info', ms = 0) {
    clearTimeout(this.timer_);
    this.element.textContent = text;
    this.element.dataset.kind = kind;
    this.element.hidden = false;
    if (ms > 0) {
      this.timer_ = setTimeout(() => this.clear(), ms);
    }
  }

  clear() {
    this.element.textContent = '';
    this.element.hidden = true;
    delete this.element.dataset.kind;
  }
}

/**
 * `GET /api/site`'s `demo_progress` (the meta `rovermap demo` writes while it builds).
 * @typedef {Object} DemoProgress
 * @property {string} stage  'preview', 'basemap', 'tiles', 'navcam', 'pending', 'done' or
 *   'stopped'.
 * @property {string} text   What is being built.
 * @property {number} done
 * @property {number} total
 * @property {number} updated  Unix time (s) of the report.
 */

/** Stages after which nothing more is coming. */
const FINISHED = new Set(['done', 'stopped']);

/** A report older than this (s) is a build that died: not shown. */
export const STALE_S = 600;

/**
 * The status line's text for a demo build report, or '' when there is nothing to say.  Pure.
 * @param {DemoProgress | null | undefined} p
 * @param {number} [now]  Unix time (s).
 * @returns {string}
 */
export function progressText(p, now = Date.now() / 1000) {
  if (!p || FINISHED.has(p.stage) || now - p.updated > STALE_S) {
    return '';
  }
  const n = p.total > 0 ? ` ${p.done}/${p.total} (${Math.round((100 * p.done) / p.total)} %)` : '';
  return `Building the demo: ${p.text}${n}…`;
}

/**
 * A status-bar line that follows the demo build (`rovermap demo` serves the map before the
 * full basemap and the Navcam mosaics are built; they fill in as they land): polls
 * `getSite` every `ms` until the build is done, then removes itself.
 */
export class BuildProgress {
  /**
   * @param {HTMLElement} bar  The status bar (the line is added to it).
   * @param {() => Promise<{demo_progress?: DemoProgress | null}>} getSite  `api.getSite`.
   * @param {number} [ms=2000]
   */
  constructor(bar, getSite, ms = 2000) {
    this.getSite = getSite;
    this.ms = ms;
    this.element = document.createElement('span');
    this.element.id = 'build-progress';
    this.element.hidden = true;
    this.element.setAttribute('role', 'status');
    bar.append(this.element);
    /** @type {ReturnType<typeof setTimeout> | undefined} */
    this.timer_ = undefined;
  }

  /**
   * Show `p`; keep polling while a build is going on.
   * @param {DemoProgress | null | undefined} p
   */
  show(p) {
    const text = progressText(p);
    this.element.textContent = text;
    this.element.hidden = !text;
    clearTimeout(this.timer_);
    if (text || (p && p.stage === 'pending')) {
      this.timer_ = setTimeout(() => this.poll(), this.ms);
    }
  }

  /** Fetch the site once and show its report (errors: try again later). */
  async poll() {
    try {
      this.show((await this.getSite()).demo_progress);
    } catch {
      this.timer_ = setTimeout(() => this.poll(), this.ms * 2);
    }
  }
}
