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
  map.getViewport().addEventListener('pointerleave', () => {
    element.textContent = '';
  });
}

/** The message line of the status bar. */
export class Messages {
  /** @param {HTMLElement} element */
  constructor(element) {
    this.element = element;
    /** @type {any} */
    this.timer_ = null;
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
