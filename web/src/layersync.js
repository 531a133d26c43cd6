/**
 * @module layersync
 * Follow the project's basemap layers live: when the change stream (`GET /api/stream`)
 * announces a new `layers_version` (a layer added, removed, restyled, or rebuilt by
 * `rovermap basemap add --replace`), fetch `GET /api/layers` again and bring the map in line
 * without reloading the page.
 *
 * {@link diffLayers} (pure) says what changed between the layers shown and the new list: a
 * layer whose tile URL template or tile grid changed is *rebuilt* (its build id is part of its
 * URLs, docs/api.md), one whose visibility, opacity, order or name changed is *restyled*.
 * {@link LayerSync} fetches and diffs (one refresh at a time, coalescing the events that arrive
 * meanwhile); {@link MapLayers} applies a diff to the OpenLayers map: an unchanged layer is not
 * touched (it does not flash), a rebuilt one gets a new layer with the new build's source,
 * drawn above the old one, which is removed once the new tiles have loaded.
 *
 * Mosaics (`navcam add --force`) follow `mosaics_version` in mosaics.js: their list, plans and
 * composites are keyed by the tile URLs, which carry the build.
 */
import OverviewMap from 'ol/control/OverviewMap.js';
import TileLayer from 'ol/layer/Tile.js';
import { tileLayer, bottomFirst } from './layers.js';

/** @typedef {import('./api/types.js').LayerEntry} LayerEntry */
/** @typedef {ReturnType<typeof tileLayer>} BasemapLayer */

/** Longest a rebuilt layer's old picture stays while the new tiles load (ms). */
export const HANDOVER_MS = 10000;

/**
 * What changed from the layers shown (`old`) to `next` (both `/api/layers`, top first).
 * @typedef {Object} LayerDiff
 * @property {LayerEntry[]} added     In `next` only.
 * @property {string[]} removed       Ids in `old` only.
 * @property {LayerEntry[]} rebuilt   New tile URL template (build) or tile grid.
 * @property {LayerEntry[]} restyled  Same tiles; visibility, opacity, position or name changed.
 * @property {string[]} unchanged     Ids of the rest.
 */

/**
 * The parts of a layer's `info` that place its tiles (a change needs a new tile grid).
 * @param {LayerEntry} e
 * @returns {string}
 */
function gridKey(e) {
  const i = e.info;
  return JSON.stringify([i.tile_size, i.width, i.height, i.max_zoom, i.resolution, i.extent]);
}

/**
 * Compare two `/api/layers` answers.  Pure.
 * @param {LayerEntry[]} old
 * @param {LayerEntry[]} next
 * @returns {LayerDiff}
 */
export function diffLayers(old, next) {
  const before = new Map(old.map((e) => [e.id, e]));
  const ids = new Set(next.map((e) => e.id));
  /** @type {LayerDiff} */
  const d = { added: [], removed: [], rebuilt: [], restyled: [], unchanged: [] };
  for (const e of old) {
    if (!ids.has(e.id)) {
      d.removed.push(e.id);
    }
  }
  for (const e of next) {
    const o = before.get(e.id);
    if (!o) {
      d.added.push(e);
    } else if (o.tile_url !== e.tile_url || o.kind !== e.kind || gridKey(o) !== gridKey(e)) {
      d.rebuilt.push(e);
    } else if (o.visible !== e.visible || o.opacity !== e.opacity ||
        o.position !== e.position || o.name !== e.name) {
      d.restyled.push(e);
    } else {
      d.unchanged.push(e.id);
    }
  }
  return d;
}

/**
 * True when nothing changed.
 * @param {LayerDiff} d
 * @returns {boolean}
 */
export function isEmpty(d) {
  return !d.added.length && !d.removed.length && !d.rebuilt.length && !d.restyled.length;
}

/**
 * Fetches the layers again when `layers_version` changes and hands each non-empty diff on.
 */
export class LayerSync {
  /**
   * @param {LayerEntry[]} entries  The layers shown.
   * @param {number} version  Their `layers_version` (-1: unknown, the first event refreshes).
   * @param {() => Promise<LayerEntry[]>} fetchLayers  `api.getLayers`.
   * @param {(d: LayerDiff, next: LayerEntry[]) => void} apply  Show a diff (MapLayers).
   * @param {(err: unknown) => void} onError
   */
  constructor(entries, version, fetchLayers, apply, onError) {
    /** @type {LayerEntry[]} */
    this.entries = entries;
    this.version = version;
    this.fetchLayers = fetchLayers;
    this.apply = apply;
    this.onError = onError;
    /** @type {Promise<void> | null} */
    this.running_ = null;
    this.again_ = false;
    /** Refreshes that changed something (tests). */
    this.applied = 0;
  }

  /**
   * A change-stream event: refresh when its `layers_version` is not the one shown.
   * @param {{layers_version?: number}} versions
   * @returns {Promise<void> | null}  The refresh started (or joined), if any.
   */
  streamed(versions) {
    const v = versions.layers_version;
    if (v === undefined || v === this.version) {
      return null;
    }
    this.version = v;
    return this.refresh();
  }

  /**
   * Fetch the layers and apply what changed (concurrent calls coalesce into one more round).
   * @returns {Promise<void>}
   */
  refresh() {
    if (this.running_) {
      this.again_ = true;
      return this.running_;
    }
    this.running_ = (async () => {
      try {
        do {
          this.again_ = false;
          const next = await this.fetchLayers();
          const d = diffLayers(this.entries, next);
          this.entries = next;
          if (!isEmpty(d)) {
            this.applied++;
            this.apply(d, next);
          }
        } while (this.again_);
      } catch (err) {
        this.onError(err);
      } finally {
        this.running_ = null;
      }
    })();
    return this.running_;
  }
}

/**
 * @typedef {Object} MapLayersParts  What {@link MapLayers} changes (main.js `MapParts`).
 * @property {import('ol/Map.js').default} map
 * @property {import('ol/proj/Projection.js').default} projection
 * @property {Map<string, BasemapLayer>} byId  Basemap layers by id (shared with the list).
 * @property {import('./still.js').StillGroup} basemaps
 * @property {import('./layers.js').LayerList} layerList
 */

/** Applies layer diffs to the map, its layer list and the overview. */
export class MapLayers {
  /**
   * @param {MapLayersParts} parts
   * @param {(source: import('ol/source/XYZ.js').default) => void} watch  Count a new
   *   source's tile loads (the loading indicator).
   */
  constructor(parts, watch) {
    this.parts = parts;
    this.watch = watch;
    /** @type {Map<string, BasemapLayer>} Old pictures of rebuilt layers, until replaced. */
    this.leaving = new Map();
  }

  /**
   * Show `d`; `next` is the whole new list (top first).
   * @param {LayerDiff} d
   * @param {LayerEntry[]} next
   */
  apply(d, next) {
    const { byId, layerList } = this.parts;
    for (const id of d.removed) {
      const layer = byId.get(id);
      byId.delete(id);
      if (layer) {
        this.drop_(layer);
      }
      this.dropLeaving_(id);
    }
    for (const e of d.rebuilt) {
      this.rebuild_(e);
    }
    for (const e of d.added) {
      this.add_(e);
    }
    for (const e of d.restyled) {
      const layer = byId.get(e.id);
      if (layer) {
        layer.setVisible(e.visible);
        layer.setOpacity(e.opacity);
        layer.setZIndex(e.position);
        layer.set('name', e.name);
      }
    }
    layerList.entries = next.map((e) => ({ ...e }));
    layerList.render();
    const stack = bottomFirst(next); // /api/layers lists them top first
    const bottom = stack.find((e) => e.kind === 'image') ?? stack[0];
    if (bottom && (d.rebuilt.includes(bottom) || d.added.includes(bottom))) {
      this.overview_(bottom.id);
    }
    this.parts.basemaps.invalidate();
  }

  /**
   * A new layer for `e`, watched and added to the map.
   * @param {LayerEntry} e
   * @returns {BasemapLayer}
   */
  add_(e) {
    const layer = tileLayer(e, this.parts.projection, this.parts.basemaps);
    const source = layer.getSource();
    if (source) {
      this.watch(source);
    }
    this.parts.byId.set(e.id, layer);
    this.parts.map.addLayer(layer);
    return layer;
  }

  /**
   * Replace a rebuilt layer: the new one goes above the old one (same z-index, added later),
   * and the old one leaves once the new one's tiles have loaded (or after HANDOVER_MS).
   * @param {LayerEntry} e
   */
  rebuild_(e) {
    const old = this.parts.byId.get(e.id);
    this.dropLeaving_(e.id);
    const layer = this.add_(e);
    if (!old) {
      return;
    }
    if (!e.visible || !old.getVisible()) {
      this.drop_(old);
      return;
    }
    this.leaving.set(e.id, old);
    const source = layer.getSource();
    let started = 0;
    let ended = 0;
    /** @type {ReturnType<typeof setTimeout> | 0} */
    let timer = 0;
    const done = () => {
      clearTimeout(timer);
      if (this.leaving.get(e.id) === old) {
        this.dropLeaving_(e.id);
      }
    };
    timer = setTimeout(done, HANDOVER_MS);
    if (source) {
      source.on('tileloadstart', () => {
        started++;
      });
      const end = () => {
        ended++;
        if (ended >= started) {
          // after this frame: the new tiles are drawn before the old picture goes
          this.parts.map.once('postrender', done);
          this.parts.map.render();
        }
      };
      source.on('tileloadend', end);
      source.on('tileloaderror', end);
    }
  }

  /**
   * Remove the old picture of a rebuilt layer, if one is still shown.
   * @param {string} id
   */
  dropLeaving_(id) {
    const old = this.leaving.get(id);
    if (old) {
      this.leaving.delete(id);
      this.drop_(old);
    }
  }

  /**
   * Take a layer off the map and out of the basemaps' group.
   * @param {BasemapLayer} layer
   */
  drop_(layer) {
    this.parts.map.removeLayer(layer);
    const g = this.parts.basemaps;
    g.layers = g.layers.filter((l) => l !== layer);
    g.invalidate();
  }

  /**
   * Point the overview thumbnail at the bottom layer's new source.
   * @param {string} id
   */
  overview_(id) {
    const source = this.parts.byId.get(id)?.getSource();
    if (!source) {
      return;
    }
    this.parts.map.getControls().forEach((c) => {
      if (c instanceof OverviewMap) {
        const first = c.getOverviewMap().getLayers().item(0);
        if (first instanceof TileLayer) {
          first.setSource(source);
        }
      }
    });
  }
}

/**
 * @typedef {Object} FollowOptions
 * @property {LayerEntry[]} entries  The layers shown (`GET /api/layers` at load).
 * @property {number} version  Their `layers_version` (-1: unknown: the first event refreshes).
 * @property {{onStream: (v: {layers_version?: number}) => void}} sync  The page's Sync: its
 *   change-stream callback is chained (what it did before still runs first).
 * @property {() => Promise<LayerEntry[]>} fetchLayers  `api.getLayers`.
 * @property {(source: import('ol/source/XYZ.js').default) => void} watch  The loading
 *   indicator's `watch`.
 * @property {(err: unknown) => void} onError
 */

/**
 * Follow `layers_version` on the page: a {@link LayerSync} applying to a {@link MapLayers},
 * fed by the change stream.
 * @param {MapLayersParts & FollowOptions} o
 * @returns {LayerSync}
 */
export function followLayers(o) {
  const ml = new MapLayers(o, o.watch);
  const ls = new LayerSync(o.entries, o.version, o.fetchLayers, (d, next) => ml.apply(d, next),
    o.onError);
  const before = o.sync.onStream;
  o.sync.onStream = (v) => {
    before(v);
    ls.streamed(v);
  };
  return ls;
}
