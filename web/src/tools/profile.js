/**
 * @module tools/profile
 * The elevation profile along the ruler's line: when the ruler has its two points, the heights
 * under the line come from `GET /api/profile` (ground metres on the body's sphere, the top-most
 * DEM layer and the Navcam DEMs at their corrected positions, with slopes) and are drawn as a
 * small SVG chart under the ruler's measurement.  The ruler (tools/ruler.js) knows nothing of
 * it: {@link attachProfile} watches the ruler panel's `data-state`.
 */
import * as api from '../api/client.js';
import { formatDistance } from '../format.js';

/**
 * @typedef {Object} DemSeries
 * @property {string} layer
 * @property {string} name
 * @property {(number | null)[]} elevation
 * @property {(number | null)[]} slope_deg
 * @property {number | null} min
 * @property {number | null} max
 * @property {number | null} gain_m
 * @property {number | null} loss_m
 */

/**
 * @typedef {Object} NavcamSeries
 * @property {(number | null)[]} height
 * @property {(number | null)[]} elevation
 * @property {(number | null)[]} point
 * @property {(number | null)[]} slope_deg
 * @property {number[]} locations
 */

/**
 * @typedef {Object} ProfileDoc
 * @property {number[][]} line
 * @property {number} n
 * @property {number} length_m
 * @property {number[]} x
 * @property {number[]} y
 * @property {number[]} distance_m
 * @property {DemSeries | null} dem
 * @property {NavcamSeries | null} navcam
 */

/**
 * @typedef {Object} RulerLike
 * @property {number[][]} points  The ruler's clicked points (site metres).
 * @property {HTMLElement} panel  Its result panel (`data-state` "done" when it has two).
 */

export const SAMPLES = 256;
const W = 300;
const H = 120;
const PAD = 4;
const SVG = 'http://www.w3.org/2000/svg';

/**
 * SVG polyline points of a series against distance, scaled into the chart box; gaps (null)
 * split the line into runs.
 * @param {number[]} dist
 * @param {(number | null)[]} values
 * @param {number} lo
 * @param {number} hi
 * @returns {string[]}  One "x,y x,y ..." string per run.
 */
export function chartRuns(dist, values, lo, hi) {
  const total = dist[dist.length - 1] || 1;
  const span = hi - lo || 1;
  /** @type {string[]} */
  const runs = [];
  /** @type {string[]} */
  let run = [];
  values.forEach((v, i) => {
    if (v === null) {
      if (run.length > 1) runs.push(run.join(' '));
      run = [];
      return;
    }
    const x = PAD + (dist[i] / total) * (W - 2 * PAD);
    const y = H - PAD - ((v - lo) / span) * (H - 2 * PAD);
    run.push(`${x.toFixed(1)},${y.toFixed(1)}`);
  });
  if (run.length > 1) runs.push(run.join(' '));
  return runs;
}

/**
 * Min and max of the non-null values, or null when there are none.
 * @param {(number | null)[]} values
 * @returns {[number, number] | null}
 */
export function range(values) {
  let lo = Infinity;
  let hi = -Infinity;
  for (const v of values) {
    if (v !== null) {
      lo = Math.min(lo, v);
      hi = Math.max(hi, v);
    }
  }
  return lo <= hi ? [lo, hi] : null;
}

/**
 * Largest absolute slope of a series, degrees, or null.
 * @param {(number | null)[]} slopes
 * @returns {number | null}
 */
export function steepest(slopes) {
  /** @type {number | null} */
  let best = null;
  for (const s of slopes) {
    if (s !== null && (best === null || Math.abs(s) > Math.abs(best))) best = s;
  }
  return best;
}

/**
 * @param {string} tag
 * @param {Record<string, string>} attrs
 * @returns {SVGElement}
 */
function svg(tag, attrs) {
  const el = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, v);
  return el;
}

/**
 * @param {string} text
 * @param {string} [className]
 * @returns {HTMLDivElement}
 */
function row(text, className) {
  const d = document.createElement('div');
  d.textContent = text;
  if (className) d.className = className;
  return d;
}

/**
 * Draw a profile document into `panel`.
 * @param {HTMLElement} panel
 * @param {ProfileDoc} doc
 */
export function drawProfile(panel, doc) {
  const h = document.createElement('h3');
  h.textContent = `Profile, ${formatDistance(doc.length_m)}`;
  /** @type {HTMLElement[]} */
  const parts = [h];
  /** @type {{values: (number | null)[], slopes: (number | null)[], colour: string, label: string, unit: string}[]} */
  const series = [];
  if (doc.dem) {
    series.push({ values: doc.dem.elevation, slopes: doc.dem.slope_deg, colour: '#ffd600',
      label: doc.dem.name, unit: 'm' });
  }
  if (doc.navcam) {
    series.push({ values: doc.navcam.height, slopes: doc.navcam.slope_deg, colour: '#4fc3f7',
      label: `Navcam DEM (${doc.navcam.locations.join(', ')})`, unit: 'm above the rover' });
  }
  if (!series.length) {
    parts.push(row('no heights under this line', 'p-empty'));
    panel.replaceChildren(...parts);
    panel.dataset.state = 'empty';
    return;
  }
  for (const s of series) {
    const r = range(s.values);
    if (!r) continue;
    const chart = /** @type {SVGSVGElement} */ (svg('svg', {
      viewBox: `0 0 ${W} ${H}`, width: String(W), height: String(H), class: 'rm-profile' }));
    chart.append(svg('rect', { x: '0', y: '0', width: String(W), height: String(H),
      fill: '#111' }));
    for (const pts of chartRuns(doc.distance_m, s.values, r[0], r[1])) {
      chart.append(svg('polyline', { points: pts, fill: 'none', stroke: s.colour,
        'stroke-width': '1.5' }));
    }
    const steep = steepest(s.slopes);
    parts.push(row(s.label, 'p-label'));
    parts.push(/** @type {HTMLElement} */ (/** @type {unknown} */ (chart)));
    parts.push(row(`${r[0].toFixed(2)} to ${r[1].toFixed(2)} ${s.unit}` +
      (steep === null ? '' : `, steepest ${steep.toFixed(1)}°`), 'p-range'));
  }
  panel.replaceChildren(...parts);
  panel.dataset.state = 'done';
}

/**
 * Show the profile of the ruler's line in `panel` whenever the ruler completes a measurement;
 * hide it when the ruler starts a new one or is switched off.
 * @param {RulerLike} ruler
 * @param {HTMLElement} panel
 * @param {(message: string) => void} [onError]
 * @returns {MutationObserver}
 */
export function attachProfile(ruler, panel, onError) {
  /** @type {AbortController | null} */
  let pending = null;
  const update = () => {
    const done = !ruler.panel.hidden && ruler.panel.dataset.state === 'done' &&
      ruler.points.length === 2;
    pending?.abort();
    pending = null;
    if (!done) {
      panel.hidden = true;
      delete panel.dataset.state;
      return;
    }
    const ctl = new AbortController();
    pending = ctl;
    panel.hidden = false;
    panel.dataset.state = 'loading';
    panel.replaceChildren(row('Profile: loading…'));
    api.getProfile(ruler.points, SAMPLES, ctl.signal).then((doc) => {
      if (pending === ctl) drawProfile(panel, doc);
    }).catch((/** @type {unknown} */ err) => {
      if (ctl.signal.aborted) return;
      panel.dataset.state = 'error';
      const msg = err instanceof Error ? err.message : String(err);
      panel.replaceChildren(row(`Profile unavailable: ${msg}`));
      onError?.(msg);
    });
  };
  const obs = new MutationObserver(update);
  obs.observe(ruler.panel, { attributes: true, attributeFilter: ['data-state', 'hidden'],
    childList: true });
  return obs;
}
