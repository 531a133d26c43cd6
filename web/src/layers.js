/**
 * @module layers
 * One `ol/layer/Tile` per layer of `GET /api/layers` (a TileGrid built from its pyramid.json)
 * and the layer list: visibility, opacity and order, persisted with `PATCH /api/layers/{id}`.
 * Below the basemaps the list shows the map's own layers (issue 10 item 6): the traverse, its
 * locations, the reference path, places, mosaics and the graticule, with visibility and
 * opacity (kept in this browser, `localStorage`); with no basemap it says how to add one.
 */
import TileLayer from 'ol/layer/Tile.js';
import { StillTileLayer } from './still.js';
import XYZ from 'ol/source/XYZ.js';
import TileGrid from 'ol/tilegrid/TileGrid.js';
import { gridOptions } from './tilegrid.js';
import * as api from './api/client.js';

/** @typedef {import('./api/types.js').LayerEntry} LayerEntry */
/** @typedef {import('./tilegrid.js').PyramidInfo} PyramidInfo */
/** @typedef {TileLayer<import('ol/source/Tile.js').default>} AnyTileLayer  A tile layer. */

/**
 * What the layers panel needs of a map layer it lists besides the basemaps: an `ol` layer, or
 * a part of one (the traverse's locations).
 * @typedef {Object} OverlayLike
 * @property {() => boolean} getVisible
 * @property {(v: boolean) => void} setVisible
 * @property {() => number} getOpacity
 * @property {(v: number) => void} setOpacity
 * @property {(key: string) => unknown} [get]  An `ol` layer's properties: a row is hidden
 *   while its layer's `empty` property is true (no reference path, places or mosaics yet).
 */

/**
 * A row of the overlays section.
 * @typedef {Object} OverlayEntry
 * @property {string} id
 * @property {string} name
 * @property {OverlayLike} layer
 */

/** Where visibility/opacity of the overlays are kept in this browser. */
export const OVERLAY_STORAGE = 'rovermap.overlays';

/** The hint shown when the project has no basemap. */
export const NO_BASEMAP_HINT = 'No basemap yet: add one with `rovermap basemap add IMAGE` ' +
  '(a GeoTIFF, JPEG 2000 or PDS image; --dem for heights). The lat/lon graticule shows ' +
  'where things are meanwhile.';

/** Class name of the basemap layers' canvas container (shared by them alone). */
export const BASEMAP_CLASS = 'rm-basemap';

/**
 * A tile source for a pyramid.
 * @param {PyramidInfo} info   The pyramid.json.
 * @param {string} url         The `{z}/{x}/{y}` URL template.
 * @param {import('ol/proj/Projection.js').default} projection
 * @param {number} [dx=0]      Shift (mosaics are stored relative to their location).
 * @param {number} [dy=0]
 * @returns {XYZ}
 */
export function pyramidSource(info, url, projection, dx = 0, dy = 0) {
  return new XYZ({
    url,
    projection,
    tileGrid: new TileGrid(gridOptions(info, dx, dy)),
    crossOrigin: null,
    transition: 0,
    wrapX: false,
  });
}

/**
 * Turn off image smoothing when the view is zoomed in past one screen pixel per layer pixel
 * (basemap pixels stay crisp above 100 %).
 * @param {AnyTileLayer} layer
 * @param {number} fullResolution  The layer's metres per pixel at its finest level.
 */
export function crispWhenMagnified(layer, fullResolution) {
  layer.on('prerender', (e) => {
    const fs = e.frameState;
    const ctx = /** @type {CanvasRenderingContext2D} */ (e.context);
    if (fs && ctx && 'imageSmoothingEnabled' in ctx) {
      ctx.imageSmoothingEnabled = fs.viewState.resolution >= fullResolution * 0.999;
    }
  });
}

/**
 * Build the tile layer of one `/api/layers` entry.
 * @param {LayerEntry} entry  `{id, name, kind, position, visible, opacity, info, tile_url}`.
 * @param {import('ol/proj/Projection.js').default} projection
 * @param {import('./still.js').StillGroup} group  The basemap layers' shared canvas, kept
 *   as it is on frames where none of them changed (a traverse drag).
 * @returns {TileLayer<XYZ>}
 */
export function tileLayer(entry, projection, group) {
  const layer = new StillTileLayer({
    group,
    // a class of their own: no other layer may draw into the basemaps' canvas, which
    // StillGroup leaves untouched on frames where the basemaps did not change
    className: BASEMAP_CLASS,
    source: pyramidSource(entry.info, entry.tile_url, projection),
    visible: entry.visible,
    opacity: entry.opacity,
    zIndex: entry.position,
    extent: entry.info.extent,
    preload: 1,
    properties: { id: entry.id, name: entry.name, kind: entry.kind },
  });
  crispWhenMagnified(layer, entry.info.resolution);
  return layer;
}

/**
 * `/api/layers` entries bottom first (lowest `position`, drawn first).  The API lists them top
 * first, as the layer panel and `rovermap basemap list` do; a higher `position` is drawn above.
 * @template {{position: number}} T
 * @param {T[]} entries
 * @returns {T[]}
 */
export function bottomFirst(entries) {
  return [...entries].sort((a, b) => a.position - b.position);
}

/**
 * The layer list panel.  Rows are drawn top layer first.
 */
export class LayerList {
  /**
   * @param {HTMLElement} element  Where the list goes.
   * @param {LayerEntry[]} entries  `/api/layers` (top first; rows are sorted by position).
   * @param {Map<string, AnyTileLayer>} byId
   * @param {(msg: string) => void} onError
   */
  constructor(element, entries, byId, onError) {
    this.element = element;
    this.entries = entries.map((e) => ({ ...e }));
    this.byId = byId;
    this.onError = onError;
    /** @type {OverlayEntry[]} The map's own layers, in the order they were added. */
    this.overlays = [];
    this.render();
  }

  /**
   * List the map's own layers (those with the property `overlay`, and the `sublayers` they
   * carry, e.g. the traverse's locations) as they are added to `map`.
   * @param {import('ol/Map.js').default} map
   */
  watch(map) {
    const consider = (/** @type {import('ol/layer/Base.js').default} */ l) => {
      if (l.get('overlay') || l.get('kind') === 'mosaics') {
        const name = l.get('kind') === 'mosaics' ? 'Navcam mosaics' : l.get('name');
        this.addOverlay({ id: String(l.get('id')), name: String(name ?? l.get('id')),
          layer: l });
      }
      // a row appears or goes when its layer gets or loses content
      l.on('propertychange', (e) => {
        if (e.key === 'empty') {
          this.render();
        }
      });
      const subs = /** @type {OverlayEntry[] | undefined} */ (l.get('sublayers'));
      for (const sub of subs ?? []) {
        this.addOverlay(sub);
      }
    };
    map.getLayers().forEach(consider);
    map.getLayers().on('add', (e) => consider(e.element));
  }

  /**
   * Add a row for one of the map's own layers (once per id); apply its saved state.
   * @param {OverlayEntry} entry
   */
  addOverlay(entry) {
    if (this.overlays.some((o) => o.id === entry.id)) {
      return;
    }
    const saved = loadOverlayState()[entry.id];
    if (saved) {
      entry.layer.setVisible(saved.visible);
      entry.layer.setOpacity(saved.opacity);
    }
    this.overlays.push(entry);
    this.render();
  }

  /** Redraw the rows. */
  render() {
    const el = this.element;
    el.replaceChildren();
    if (this.entries.length === 0) {
      const hint = document.createElement('li');
      hint.className = 'rm-layer-hint';
      hint.textContent = NO_BASEMAP_HINT;
      el.append(hint);
    }
    const sorted = [...this.entries].sort((a, b) => b.position - a.position);
    sorted.forEach((e, k) => {
      const row = document.createElement('li');
      row.className = 'rm-layer';
      row.dataset.layer = e.id;
      const vis = document.createElement('input');
      vis.type = 'checkbox';
      vis.checked = e.visible;
      vis.title = 'Visible';
      vis.className = 'rm-layer-visible';
      vis.addEventListener('change', () => this.update(e, { visible: vis.checked }));
      const name = document.createElement('span');
      name.className = 'rm-layer-name';
      name.textContent = `${e.name} (${e.kind})`;
      const op = document.createElement('input');
      op.type = 'range';
      op.min = '0';
      op.max = '1';
      op.step = '0.05';
      op.value = String(e.opacity);
      op.title = 'Opacity';
      op.className = 'rm-layer-opacity';
      op.addEventListener('input', () => this.byId.get(e.id)?.setOpacity(Number(op.value)));
      op.addEventListener('change', () => this.update(e, { opacity: Number(op.value) }));
      const up = button('▲', 'Move up', 'rm-layer-up', k === 0, () => this.move(e, +1));
      const down = button('▼', 'Move down', 'rm-layer-down', k === sorted.length - 1,
        () => this.move(e, -1));
      row.append(vis, name, op, up, down);
      el.append(row);
    });
    for (const o of this.overlays.filter((x) => !isEmpty(x))) {
      el.append(this.overlayRow_(o));
    }
  }

  /**
   * @param {OverlayEntry} o
   * @returns {HTMLLIElement}
   */
  overlayRow_(o) {
    const row = document.createElement('li');
    row.className = 'rm-layer rm-overlay';
    row.dataset.layer = o.id;
    const vis = document.createElement('input');
    vis.type = 'checkbox';
    vis.checked = o.layer.getVisible();
    vis.title = 'Visible';
    vis.className = 'rm-layer-visible';
    const name = document.createElement('span');
    name.className = 'rm-layer-name';
    name.textContent = o.name;
    const op = document.createElement('input');
    op.type = 'range';
    op.min = '0';
    op.max = '1';
    op.step = '0.05';
    op.value = String(o.layer.getOpacity());
    op.title = 'Opacity';
    op.className = 'rm-layer-opacity';
    const save = () => saveOverlayState(o.id, o.layer.getVisible(), o.layer.getOpacity());
    vis.addEventListener('change', () => {
      o.layer.setVisible(vis.checked);
      save();
    });
    op.addEventListener('input', () => o.layer.setOpacity(Number(op.value)));
    op.addEventListener('change', save);
    row.append(vis, name, op);
    return row;
  }

  /**
   * Apply and persist a change of one layer.
   * @param {LayerEntry} entry
   * @param {{visible?: boolean, opacity?: number, position?: number}} fields
   */
  async update(entry, fields) {
    Object.assign(entry, fields);
    this.apply(entry);
    try {
      Object.assign(entry, await api.patchLayer(entry.id, fields));
    } catch (err) {
      this.onError(`Could not save layer ${entry.name}: ${/** @type {Error} */ (err).message}`);
    }
  }

  /**
   * Swap a layer with its neighbour above (+1) or below (-1).
   * @param {LayerEntry} entry
   * @param {number} dir
   */
  async move(entry, dir) {
    const sorted = [...this.entries].sort((a, b) => a.position - b.position);
    const i = sorted.indexOf(entry);
    const other = sorted[i + dir];
    if (!other) {
      return;
    }
    const [pa, pb] = [entry.position, other.position];
    entry.position = pb;
    other.position = pa;
    this.apply(entry);
    this.apply(other);
    this.render();
    try {
      await api.patchLayer(entry.id, { position: pb });
      await api.patchLayer(other.id, { position: pa });
    } catch (err) {
      this.onError(`Could not save the layer order: ${/** @type {Error} */ (err).message}`);
    }
  }

  /**
   * Push an entry's state into its OpenLayers layer.
   * @param {LayerEntry} e
   */
  apply(e) {
    const layer = this.byId.get(e.id);
    if (layer) {
      layer.setVisible(e.visible);
      layer.setOpacity(e.opacity);
      layer.setZIndex(e.position);
    }
  }
}

/**
 * @param {string} text
 * @param {string} title
 * @param {string} className
 * @param {boolean} disabled
 * @param {() => void} onClick
 * @returns {HTMLButtonElement}
 */
function button(text, title, className, disabled, onClick) {
  const b = document.createElement('button');
  b.type = 'button';
  b.textContent = text;
  b.title = title;
  b.className = className;
  b.disabled = disabled;
  b.addEventListener('click', onClick);
  return b;
}

/**
 * True when an overlay row's layer says it has nothing to show (its `empty` property).
 * @param {OverlayEntry} o
 * @returns {boolean}
 */
export function isEmpty(o) {
  return o.layer.get?.('empty') === true;
}

/**
 * The overlays' saved state in this browser.
 * @returns {Object<string, {visible: boolean, opacity: number}>}
 */
function loadOverlayState() {
  try {
    const v = JSON.parse(globalThis.localStorage?.getItem(OVERLAY_STORAGE) ?? '{}');
    return v && typeof v === 'object' ? v : {};
  } catch {
    return {};
  }
}

/**
 * @param {string} id
 * @param {boolean} visible
 * @param {number} opacity
 */
function saveOverlayState(id, visible, opacity) {
  try {
    const all = loadOverlayState();
    all[id] = { visible, opacity };
    globalThis.localStorage?.setItem(OVERLAY_STORAGE, JSON.stringify(all));
  } catch {
    // private mode or storage full: the state lasts for this page only
  }
}
