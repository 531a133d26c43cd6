/**
 * @module details
 * The location details panel (`GET /api/locations/{idx}`): sol, site/drive, stereo pairs,
 * reported and corrected position (both ways), the correction history, observations and plans;
 * typed position entry (site metres or lon/lat), reset, and "Show only this mosaic"; with a
 * {@link module:proposals} controller, "Suggest position" / "Suggest all" and the open
 * suggestion's accept / reject.
 */
import { siteToLonLat, lonLatToSite } from './coords.js';
import { formatSite, formatLonLat } from './format.js';

/** @typedef {import('./api/types.js').LocationDetails} LocationDetails */

/**
 * @typedef {Object} DetailsCallbacks
 * @property {(idx: number, x: number, y: number) => void} move   Typed position entry.
 * @property {(idx: number) => void} reset                        Remove the correction.
 * @property {(idx: number, only: boolean) => void} showOnly      "Show only this mosaic".
 * @property {(idx: number, where: 'front' | 'back') => void} order  Mosaic draw order.
 * @property {() => void} close
 */

/**
 * @param {string} tag
 * @param {Object<string, string>} [attrs]
 * @param {(Node | string)[]} [children]
 * @returns {HTMLElement}
 */
function el(tag, attrs = {}, children = []) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') {
      e.className = v;
    } else {
      e.setAttribute(k, v);
    }
  }
  e.append(...children);
  return e;
}

/** The details panel. */
export class DetailsPanel {
  /**
   * @param {HTMLElement} element
   * @param {import('./coords.js').Frame} frame
   * @param {DetailsCallbacks} callbacks
   */
  constructor(element, frame, callbacks) {
    this.element = element;
    this.frame = frame;
    this.cb = callbacks;
    /** @type {LocationDetails | null} The location shown. */
    this.loc = null;
    /** @type {boolean} "Show only this mosaic" state, kept across reloads. */
    this.only = false;
    /** @type {LocationDetails | null} A refresh that waits until the user stops typing. */
    this.pending_ = null;
    /** @type {import('./proposals.js').ProposalsController | null} Position suggestions. */
    this.proposals = null;
    element.addEventListener('focusout', (e) => {
      const to = /** @type {FocusEvent} */ (e).relatedTarget;
      if (this.pending_ && !(to instanceof Node && element.contains(to))) {
        const loc = this.pending_;
        this.pending_ = null;
        this.show(loc);
      }
    });
  }

  /** True while the user types in one of the panel's fields. */
  get typing() {
    const a = document.activeElement;
    return !!a && a.tagName === 'INPUT' && this.element.contains(a);
  }

  /**
   * Show a location.
   * @param {LocationDetails} loc  `GET /api/locations/{idx}`.
   */
  show(loc) {
    if (this.loc && this.loc.idx === loc.idx && this.typing) {
      this.pending_ = loc; // do not clobber what is being typed
      return;
    }
    this.pending_ = null;
    if (!this.loc || this.loc.idx !== loc.idx) {
      this.only = false;
    }
    this.loc = loc;
    const f = this.frame;
    const both = (/** @type {number[]} */ p) =>
      `${formatSite(p[0], p[1])} | ${formatLonLat(...siteToLonLat(f, p[0], p[1]))}`;
    const dl = el('dl', { class: 'rm-facts' });
    const fact = (/** @type {string} */ k, /** @type {string} */ v, /** @type {string} */ c) =>
      dl.append(el('dt', {}, [k]), el('dd', { class: c }, [v]));
    fact('Sol', String(loc.sol), 'd-sol');
    fact('Site / drive', `${loc.site} / ${loc.drive}`, 'd-sitedrive');
    fact('Stereo pairs', String(loc.pairs), 'd-pairs');
    fact('Reported', both(loc.reported), 'd-reported');
    fact('Corrected', both(loc.corrected) + (loc.anchored ? '' : ' (not corrected here)'),
      'd-corrected');

    const xIn = el('input', { type: 'number', step: '0.01', class: 'd-x', 'aria-label': 'x (m)',
      value: loc.corrected[0].toFixed(2) });
    const yIn = el('input', { type: 'number', step: '0.01', class: 'd-y', 'aria-label': 'y (m)',
      value: loc.corrected[1].toFixed(2) });
    const [lon, lat] = siteToLonLat(f, loc.corrected[0], loc.corrected[1]);
    const lonIn = el('input', { type: 'number', step: '0.0000001', class: 'd-lon',
      'aria-label': 'lon (°E)', value: lon.toFixed(7) });
    const latIn = el('input', { type: 'number', step: '0.0000001', class: 'd-lat',
      'aria-label': 'lat (°)', value: lat.toFixed(7) });
    const num = (/** @type {HTMLElement} */ i) => Number(/** @type {HTMLInputElement} */ (i).value);
    const moveXY = el('button', { type: 'button', class: 'd-move-xy' }, ['Move']);
    moveXY.addEventListener('click', () => {
      if (Number.isFinite(num(xIn)) && Number.isFinite(num(yIn))) {
        this.cb.move(loc.idx, num(xIn), num(yIn));
      }
    });
    const moveLL = el('button', { type: 'button', class: 'd-move-lonlat' }, ['Move']);
    moveLL.addEventListener('click', () => {
      if (Number.isFinite(num(lonIn)) && Number.isFinite(num(latIn))) {
        const [x, y] = lonLatToSite(f, num(lonIn), num(latIn));
        this.cb.move(loc.idx, x, y);
      }
    });
    for (const i of [xIn, yIn, lonIn, latIn]) {
      i.addEventListener('keydown', (e) => e.stopPropagation());
    }
    const entry = el('div', { class: 'rm-entry' }, [
      el('div', {}, ['x ', xIn, ' y ', yIn, ' m ', moveXY]),
      el('div', {}, ['lon ', lonIn, ' lat ', latIn, ' ° ', moveLL]),
    ]);
    const reset = el('button', { type: 'button', class: 'd-reset' }, ['Reset correction']);
    /** @type {HTMLButtonElement} */ (reset).disabled = !loc.anchored;
    reset.addEventListener('click', () => this.cb.reset(loc.idx));

    const parts = [
      el('header', {}, [
        el('h2', {}, [`Location ${loc.idx}`]),
        (() => {
          const b = el('button', { type: 'button', class: 'd-close', title: 'Close' }, ['×']);
          b.addEventListener('click', () => this.cb.close());
          return b;
        })(),
      ]),
      dl, entry, reset,
    ];
    if (loc.mosaic) {
      const cb = /** @type {HTMLInputElement} */ (el('input', { type: 'checkbox',
        class: 'd-only' }));
      cb.checked = this.only;
      cb.addEventListener('change', () => {
        this.only = cb.checked;
        this.cb.showOnly(loc.idx, cb.checked);
      });
      const front = el('button', { type: 'button', class: 'd-front',
        title: 'Draw this mosaic above the others' }, ['Bring to front']);
      front.addEventListener('click', () => this.cb.order(loc.idx, 'front'));
      const back = el('button', { type: 'button', class: 'd-back',
        title: 'Draw this mosaic below the others' }, ['Send to back']);
      back.addEventListener('click', () => this.cb.order(loc.idx, 'back'));
      parts.push(el('div', { class: 'rm-mosaic' }, [
        el('label', { class: 'rm-only' }, [cb, ' Show only this mosaic']), ' ', front, ' ', back,
      ]));
    }
    if (loc.mosaic && this.proposals) {
      parts.push(suggestion(loc.idx, this.proposals));
    }
    const hist = el('ol', { class: 'd-history' });
    for (const h of loc.history || []) {
      const to = h.to ? formatSite(h.to[0], h.to[1]) : '—';
      hist.append(el('li', {}, [`${h.ts} ${h.user}: ${h.kind} → ${to}`]));
    }
    parts.push(el('h3', {}, ['Correction history']),
      (loc.history || []).length ? hist : el('p', { class: 'd-history' }, ['none']));
    const meta = el('ul', { class: 'd-meta' });
    for (const m of loc.meta || []) {
      meta.append(el('li', {}, [el('b', {}, [m.kind]), ': ', describe(m.data)]));
    }
    parts.push(el('h3', {}, ['Observations and plans']),
      (loc.meta || []).length ? meta : el('p', { class: 'd-meta' }, ['none']));
    this.element.replaceChildren(...parts);
    this.element.hidden = false;
    this.element.dataset.idx = String(loc.idx);
  }

  hide() {
    this.loc = null;
    this.pending_ = null;
    this.only = false;
    this.element.hidden = true;
    this.element.replaceChildren();
    delete this.element.dataset.idx;
  }
}

/**
 * The "Suggested position" block: the open suggestion (position, heading, confidence; accept or
 * reject) and the buttons that ask for one.
 * @param {number} idx
 * @param {import('./proposals.js').ProposalsController} pc
 * @returns {HTMLElement}
 */
function suggestion(idx, pc) {
  const box = el('div', { class: 'rm-suggest' });
  const p = pc.get(idx);
  const running = !!pc.batch && pc.batch.running;
  if (p) {
    const verdict = p.confident ? 'confident' : 'no confident match';
    const heading = p.heading_deg === null ? '' :
      `, heading ${p.heading_deg.toFixed(1)}° (${(p.rotation_deg ?? 0) >= 0 ? '+' : ''}` +
      `${(p.rotation_deg ?? 0).toFixed(1)}°)`;
    box.append(el('p', { class: 'd-suggestion' }, [
      `${formatSite(p.x, p.y)}${heading}: ${Math.round(p.confidence * 100)} % (${verdict})`]));
    const accept = el('button', { type: 'button', class: 'd-accept',
      title: 'Move the location here (an ordinary correction you can undo)' }, ['Accept']);
    accept.addEventListener('click', () => pc.accept(idx));
    const reject = el('button', { type: 'button', class: 'd-reject',
      title: 'Hide this suggestion' }, ['Reject']);
    reject.addEventListener('click', () => pc.reject(idx));
    box.append(accept, ' ', reject, ' ');
  }
  const one = el('button', { type: 'button', class: 'd-suggest',
    title: 'Register this mosaic to the basemap and suggest where it is' },
  ['Suggest position']);
  one.addEventListener('click', () => {
    /** @type {HTMLButtonElement} */ (one).disabled = true;
    one.textContent = 'Suggesting…';
    pc.suggest(idx);
  });
  const all = el('button', { type: 'button', class: 'd-suggest-all',
    title: 'Suggest positions for every location with a mosaic' },
  [running && pc.batch ? `Suggesting ${pc.batch.done} / ${pc.batch.total}…` : 'Suggest all']);
  /** @type {HTMLButtonElement} */ (all).disabled = running;
  all.addEventListener('click', () => pc.suggestAll());
  box.append(one, ' ', all);
  return el('div', {}, [el('h3', {}, ['Suggested position']), box]);
}

/**
 * One line of text for a metadata record.
 * @param {unknown} data
 * @returns {string}
 */
export function describe(data) {
  if (data === null || typeof data !== 'object') {
    return String(data);
  }
  return Object.entries(data).map(([k, v]) =>
    `${k}: ${typeof v === 'object' ? JSON.stringify(v) : v}`).join('; ');
}
