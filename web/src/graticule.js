/**
 * @module graticule
 * A labelled lat/lon graticule (issue 10 item 6: an empty map is never black).  In the site's
 * equirectangular frame (coords.js) meridians are vertical lines and parallels horizontal
 * ones, so the grid is drawn straight: a "nice" step in degrees giving a few lines across the
 * view ({@link niceStep}), each labelled in degrees east / north-south.  Shown by default
 * when the project has no basemap; listed in the layers panel.
 */
import Layer from 'ol/layer/Layer.js';
import { siteToLonLat, lonLatToSite } from './coords.js';

/** z-index: above the basemaps, below the traverse. */
export const GRATICULE_Z = 1500;

/**
 * The step (degrees) from 1, 2, 5 x 10^k giving at most `lines` lines over `span` degrees.
 * @param {number} span   Degrees across the view.
 * @param {number} [lines=6]
 * @returns {number}
 */
export function niceStep(span, lines = 6) {
  if (!(span > 0) || !Number.isFinite(span)) {
    return 1;
  }
  const raw = span / lines;
  const k = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [1, 2, 5, 10]) {
    if (m * k >= raw) {
      return Number((m * k).toPrecision(6));
    }
  }
  return Number((10 * k).toPrecision(6));
}

/**
 * The grid values (multiples of `step`) in [lo, hi].
 * @param {number} lo
 * @param {number} hi
 * @param {number} step
 * @returns {number[]}
 */
export function gridValues(lo, hi, step) {
  /** @type {number[]} */
  const out = [];
  const first = Math.ceil(lo / step);
  for (let k = first; k * step <= hi && out.length < 1000; k++) {
    out.push(Number((k * step).toPrecision(12)));
  }
  return out;
}

/**
 * A label: "175.48°E" (east longitude, 0..360), "14.57°S", with as many decimals as the
 * step needs.
 * @param {number} v      Degrees.
 * @param {number} step   Grid step, degrees.
 * @param {'lon' | 'lat'} axis
 * @returns {string}
 */
export function gridLabel(v, step, axis) {
  const digits = Math.max(0, Math.min(8, -Math.floor(Math.log10(step) + 1e-9)));
  if (axis === 'lon') {
    // planetocentric east longitude, 0..360 (the Mars convention)
    return `${(((v % 360) + 360) % 360).toFixed(digits)}°E`;
  }
  return `${Math.abs(v).toFixed(digits)}°${v < 0 ? 'S' : 'N'}`;
}

/**
 * The graticule layer.
 * @param {import('./coords.js').Frame} frame
 * @param {{visible?: boolean}} [options]
 * @returns {Layer}
 */
export function graticuleLayer(frame, { visible = true } = {}) {
  const canvas = document.createElement('canvas');
  canvas.className = 'rm-graticule';
  canvas.style.position = 'absolute';
  canvas.style.left = '0';
  canvas.style.top = '0';
  canvas.style.width = '100%';
  canvas.style.height = '100%';
  canvas.style.pointerEvents = 'none';
  const layer = new Layer({
    render: (fs) => {
      drawGraticule(canvas, fs, frame);
      return canvas;
    },
    zIndex: GRATICULE_Z,
    visible,
    properties: { id: 'graticule', name: 'Lat/lon graticule', overlay: true },
  });
  return layer;
}

/**
 * Draw the grid of the frame state's view on `canvas`.
 * @param {HTMLCanvasElement} canvas
 * @param {import('ol/Map.js').FrameState} fs
 * @param {import('./coords.js').Frame} frame
 */
export function drawGraticule(canvas, fs, frame) {
  const pr = fs.pixelRatio;
  const [wCss, hCss] = fs.size;
  const w = Math.round(wCss * pr);
  const h = Math.round(hCss * pr);
  if (canvas.width !== w || canvas.height !== h) {
    canvas.width = w;
    canvas.height = h;
  }
  const ctx = /** @type {CanvasRenderingContext2D} */ (canvas.getContext('2d'));
  ctx.clearRect(0, 0, w, h);
  if (!fs.extent) {
    return;
  }
  const [x0, y0, x1, y1] = fs.extent;
  const [lonA, latA] = siteToLonLat(frame, x0, y0);
  const [lonB, latB] = siteToLonLat(frame, x1, y1);
  const tf = fs.coordinateToPixelTransform;
  const px = (/** @type {number} */ x, /** @type {number} */ y) =>
    [(tf[0] * x + tf[2] * y + tf[4]) * pr, (tf[1] * x + tf[3] * y + tf[5]) * pr];
  const lonStep = niceStep(Math.abs(lonB - lonA));
  const latStep = niceStep(Math.abs(latB - latA));
  ctx.strokeStyle = 'rgba(160, 200, 255, 0.45)';
  ctx.lineWidth = pr;
  ctx.fillStyle = 'rgba(200, 225, 255, 0.9)';
  ctx.font = `${11 * pr}px system-ui, sans-serif`;
  ctx.textBaseline = 'top';
  ctx.beginPath();
  const lons = gridValues(Math.min(lonA, lonB), Math.max(lonA, lonB), lonStep);
  const lats = gridValues(Math.min(latA, latB), Math.max(latA, latB), latStep);
  for (const lon of lons) {
    const [x] = lonLatToSite(frame, lon, latA);
    const [sx] = px(x, y0);
    ctx.moveTo(Math.round(sx) + 0.5, 0);
    ctx.lineTo(Math.round(sx) + 0.5, h);
  }
  for (const lat of lats) {
    const [, y] = lonLatToSite(frame, lonA, lat);
    const [, sy] = px(x0, y);
    ctx.moveTo(0, Math.round(sy) + 0.5);
    ctx.lineTo(w, Math.round(sy) + 0.5);
  }
  ctx.stroke();
  for (const lon of lons) {
    const [x] = lonLatToSite(frame, lon, latA);
    const [sx] = px(x, y0);
    ctx.fillText(gridLabel(lon, lonStep, 'lon'), sx + 3 * pr, 3 * pr);
  }
  ctx.textBaseline = 'bottom';
  for (const lat of lats) {
    const [, y] = lonLatToSite(frame, lonA, lat);
    const [, sy] = px(x0, y);
    ctx.fillText(gridLabel(lat, latStep, 'lat'), 3 * pr, sy - 2 * pr);
  }
}
