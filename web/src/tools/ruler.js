/**
 * @module tools/ruler
 * The ruler tool (paper II): click two points to see their positions (site metres and lon/lat),
 * the ground distance between them on the body's sphere (haversine with the body's radius from
 * `GET /api/site`, as pyproj's Geod on the server: true at every latitude, where site metres
 * are not) and the bearing from the first to the second (degrees clockwise from true north,
 * along the great circle).  A third click starts a new measurement.
 */
import Feature from 'ol/Feature.js';
import Point from 'ol/geom/Point.js';
import LineString from 'ol/geom/LineString.js';
import { siteToLonLat } from '../coords.js';
import { formatSite, formatLonLat, formatDistance, formatBearing } from '../format.js';
import { haversine, geoBearing } from '../geometry.js';
import { marksLayer } from './markers.js';
import { line } from './query.js';

/** @typedef {import('./tool.js').ClickTool} ClickTool */

/** @implements {ClickTool} */
export class RulerTool {
  /**
   * @param {import('ol/Map.js').default} map
   * @param {import('../coords.js').Frame} frame
   * @param {HTMLElement} panel  Where the measurement is written.
   */
  constructor(map, frame, panel) {
    this.id = 'ruler';
    this.title = 'Measure distance and bearing between two points';
    this.icon = '↔';
    this.frame = frame;
    this.panel = panel;
    this.layer = marksLayer('#ff9800');
    this.layer.setVisible(false);
    map.addLayer(this.layer);
    /** @type {number[][]} */
    this.points = [];
  }

  activate() {
    this.layer.setVisible(true);
    this.panel.hidden = false;
    this.panel.replaceChildren(line('Ruler', 'click the first point'));
  }

  deactivate() {
    this.layer.setVisible(false);
    this.layer.getSource()?.clear();
    this.points = [];
    this.panel.hidden = true;
  }

  /** @param {number[]} c */
  click(c) {
    if (this.points.length >= 2) {
      this.points = [];
    }
    this.points.push([c[0], c[1]]);
    const src = this.layer.getSource();
    src?.clear();
    for (const p of this.points) {
      src?.addFeature(new Feature(new Point(p)));
    }
    if (this.points.length === 2) {
      src?.addFeature(new Feature(new LineString(this.points)));
    }
    this.show();
  }

  /** Write the measurement so far. */
  show() {
    const rows = this.points.map((p, i) => {
      const [lon, lat] = siteToLonLat(this.frame, p[0], p[1]);
      return line(`Point ${i + 1}`, `${formatSite(p[0], p[1])} | ${formatLonLat(lon, lat)}`,
        `r-p${i + 1}`);
    });
    if (this.points.length === 2) {
      const [a, b] = this.points.map((p) => siteToLonLat(this.frame, p[0], p[1]));
      rows.push(line('Distance', formatDistance(haversine(a[0], a[1], b[0], b[1],
        this.frame.radius)), 'r-distance'));
      rows.push(line('Bearing', formatBearing(geoBearing(a[0], a[1], b[0], b[1])), 'r-bearing'));
      this.panel.dataset.state = 'done';
    } else {
      rows.push(line('Ruler', 'click the second point'));
      this.panel.dataset.state = 'partial';
    }
    this.panel.replaceChildren(...rows);
  }
}
