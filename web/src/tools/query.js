/**
 * @module tools/query
 * The query tool (paper II): click a point to see its site x/y in metres, lon/lat, each image
 * layer's pixel value there and the elevation where a DEM covers it (`GET /api/query`).
 */
import Feature from 'ol/Feature.js';
import Point from 'ol/geom/Point.js';
import * as api from '../api/client.js';
import { siteToLonLat } from '../coords.js';
import { formatSite, formatLonLat } from '../format.js';
import { marksLayer } from './markers.js';

/** @typedef {import('./tool.js').ClickTool} ClickTool */

/** @implements {ClickTool} */
export class QueryTool {
  /**
   * @param {import('ol/Map.js').default} map
   * @param {import('../coords.js').Frame} frame
   * @param {HTMLElement} panel  Where the result is written.
   * @param {(msg: string) => void} onError
   */
  constructor(map, frame, panel, onError) {
    this.id = 'query';
    this.title = 'Query a point';
    this.icon = '?';
    this.frame = frame;
    this.panel = panel;
    this.onError = onError;
    this.layer = marksLayer('#00e5ff');
    this.layer.setVisible(false);
    map.addLayer(this.layer);
    /** @type {number} Sequence number: only the last click's answer is shown. */
    this.seq_ = 0;
  }

  activate() {
    this.layer.setVisible(true);
    this.panel.hidden = false;
  }

  deactivate() {
    this.layer.setVisible(false);
    this.layer.getSource()?.clear();
    this.panel.hidden = true;
  }

  /** @param {number[]} c */
  async click(c) {
    const seq = ++this.seq_;
    const src = this.layer.getSource();
    src?.clear();
    src?.addFeature(new Feature(new Point(c)));
    this.panel.replaceChildren(line('Querying…'));
    this.panel.dataset.state = 'loading';
    try {
      const r = await api.query(c[0], c[1]);
      if (seq === this.seq_) {
        this.show(r);
      }
    } catch (err) {
      this.panel.dataset.state = 'error';
      this.onError(`Query failed: ${/** @type {Error} */ (err).message}`);
    }
  }

  /**
   * @param {import('../api/types.js').QueryAnswer} r  The `/api/query` answer.
   */
  show(r) {
    const [lon, lat] = r.lon != null && r.lat != null ? [r.lon, r.lat]
      : siteToLonLat(this.frame, r.x, r.y);
    const rows = [
      line('Site', formatSite(r.x, r.y), 'q-site'),
      line('Lat/lon', formatLonLat(lon, lat), 'q-lonlat'),
    ];
    for (const p of r.pixels || []) {
      const v = Array.isArray(p.value) ? p.value.join(', ') : String(p.value);
      rows.push(line(`${p.name}`, `pixel ${v}`, 'q-pixel'));
    }
    if (r.elevation) {
      rows.push(line(`Elevation (${r.elevation.name})`,
        `${Number(r.elevation.value).toFixed(2)} m`, 'q-elevation'));
    } else {
      rows.push(line('Elevation', 'no DEM here', 'q-elevation'));
    }
    if (r.navcam) {
      rows.push(line(`Navcam height (location ${r.navcam.point})`,
        `${Number(r.navcam.height).toFixed(3)} m`, 'q-navcam'));
    }
    this.panel.replaceChildren(...rows);
    this.panel.dataset.state = 'done';
  }
}

/**
 * @param {string} label
 * @param {string} [value]
 * @param {string} [className]
 * @returns {HTMLElement}
 */
export function line(label, value, className) {
  const d = document.createElement('div');
  if (className) {
    d.className = className;
  }
  const b = document.createElement('b');
  b.textContent = label;
  d.append(b);
  if (value !== undefined) {
    d.append(': ', value);
  }
  return d;
}
