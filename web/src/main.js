/**
 * @module main
 * The map page's composition root: fetch the site and its layers, build the map, its controls
 * and tools, the traverse and the editing machinery, and wire them to the page's elements
 * (index.html).  `window.rovermap` exposes the parts for tests and debugging.
 */
import ScaleLine from 'ol/control/ScaleLine.js';
import * as api from './api/client.js';
import { makeFrame, siteToLonLat } from './coords.js';
import { createMap } from './map.js';
import { tileLayer, LayerList } from './layers.js';
import { overviewMap } from './overview.js';
import { ZoomReadout } from './zoomreadout.js';
import { placesLayer } from './places.js';
import { TraverseView } from './traverse.js';
import { StillGroup } from './still.js';
import { DetailsPanel } from './details.js';
import { Toolbar } from './tools/toolbar.js';
import { QueryTool } from './tools/query.js';
import { RulerTool } from './tools/ruler.js';
import { Messages, pointerReadout } from './status.js';
import { LoadingIndicator } from './loading.js';
import { Sync } from './sync.js';
import { shortcut, nudgeOffset, NudgeBuffer } from './history.js';
import { formatBoth } from './format.js';

/**
 * @param {string} sel
 * @returns {HTMLElement}
 */
const $ = (sel) => /** @type {HTMLElement} */ (document.querySelector(sel));

/**
 * True when a key event is typed into a form field (then it is not a map shortcut).
 * @param {Event} e
 * @returns {boolean}
 */
function inField(e) {
  const t = /** @type {HTMLElement} */ (e.target);
  return !!t && (t.tagName === 'INPUT' || t.tagName === 'TEXTAREA' || t.tagName === 'SELECT' ||
    t.isContentEditable);
}

/** Build the page. */
export async function start() {
  const messages = new Messages($('#message'));
  const loading = new LoadingIndicator($('#loading'));
  loading.job('site', true);
  /** @type {any} */
  let site;
  /** @type {any[]} */
  let entries;
  try {
    [site, entries] = await Promise.all([api.getSite(), api.getLayers()]);
  } catch (err) {
    messages.show(`Could not load the site: ${/** @type {Error} */ (err).message}`, 'error');
    loading.job('site', false);
    return null;
  }
  loading.job('site', false);
  $('#site-name').textContent = site.name;
  document.title = `${site.name} — rovermap`;
  const frame = makeFrame(site.frame);
  const extent = site.extent;
  const bottom = entries.find((l) => l.kind === 'image') ?? entries[0];
  const fullResolution = bottom
    ? bottom.info.resolution
    : Math.max(extent[2] - extent[0], extent[3] - extent[1]) / 1024;

  const { map, view, projection } = createMap({ target: $('#map'), extent, fullResolution });
  /** @type {Map<string, import('ol/layer/Tile.js').default<any>>} */
  const byId = new Map();
  const basemaps = new StillGroup();
  for (const e of entries) {
    const layer = tileLayer(e, projection, basemaps);
    byId.set(e.id, layer);
    loading.watch(/** @type {any} */ (layer.getSource()));
    map.addLayer(layer);
  }
  if (bottom) {
    map.addControl(overviewMap(/** @type {any} */ (byId.get(bottom.id)?.getSource()),
      projection, extent));
  }
  map.addControl(new ScaleLine({ units: 'metric', minWidth: 96, className: 'ol-scale-line' }));
  const readout = new ZoomReadout({ fullResolution });
  map.addControl(readout);
  const layerList = new LayerList($('#layers'), entries, byId, (m) => messages.show(m, 'error'));

  // place names
  try {
    map.addLayer(placesLayer(await api.getPlaces()));
  } catch (err) {
    messages.show(`Could not load place names: ${/** @type {Error} */ (err).message}`, 'error');
  }

  // traverse, details, shared state
  const tview = new TraverseView(map, fullResolution);
  /** @type {DetailsPanel} */
  let details;
  const showDetails = async (/** @type {number} */ idx) => {
    try {
      const loc = await api.getLocation(idx);
      if (tview.selected === idx) {
        details.show(loc);
      }
    } catch (err) {
      messages.show(`Could not load location ${idx}: ${/** @type {Error} */ (err).message}`,
        'error');
    }
  };
  /** @type {any} */
  let mosaics = null;
  const sync = new Sync({
    view: tview, messages, loading,
    onReload: () => {
      if (tview.selected >= 0) {
        showDetails(tview.selected);
      }
      mosaics?.update();
    },
    onStream: (v) => {
      if (mosaics && v.mosaics_version !== undefined && v.mosaics_version !== mosaicsVersion) {
        mosaicsVersion = v.mosaics_version;
        mosaics.load();
      }
    },
  });
  let mosaicsVersion = site.mosaics_version;
  sync.traverseVersion = site.traverse_version ?? -1;
  const select = (/** @type {number} */ idx) => {
    tview.select(idx);
    if (idx >= 0) {
      showDetails(idx);
    } else {
      details.hide();
    }
    mosaics?.update();
  };
  /** @type {(idx: number, x: number, y: number) => Promise<boolean>} */
  const correct = (idx, x, y) =>
    sync.edit(`your correction of location ${idx}`, (base) => api.postCorrection(idx, x, y, base));
  details = new DetailsPanel($('#details'), frame, {
    move: (idx, x, y) => correct(idx, x, y),
    reset: (idx) => sync.edit(`the reset of location ${idx}`,
      (base) => api.resetCorrection(idx, base)),
    showOnly: () => mosaics?.update(),
    order: async (idx, where) => {
      try {
        await api.setMosaicOrder(idx, where);
        await mosaics?.load();
      } catch (err) {
        messages.show(`Could not reorder the mosaic: ${/** @type {Error} */ (err).message}`,
          'error');
      }
    },
    close: () => select(-1),
  });
  await sync.reload();
  sync.subscribe();

  // tools
  const toolbar = new Toolbar($('#tools'), map, extent);
  toolbar.addTool(new QueryTool(map, frame, $('#query-result'), (m) => messages.show(m, 'error')));
  toolbar.addTool(new RulerTool(map, frame, $('#ruler-result')));
  map.on('singleclick', (e) => {
    if (!toolbar.click(e.coordinate)) {
      select(tview.hit(e.coordinate));
    }
  });
  pointerReadout(map, frame, $('#pointer'));

  // drag, nudge, undo/redo (drag.js needs fabric.js; without it the map still works)
  /** @type {any} */
  let rebender = null;
  try {
    const drag = await import('./drag.js');
    rebender = new drag.Rebender(tview);
    const interaction = new drag.LocationDrag(tview, rebender, (idx, x, y) => {
      sync.release();
      correct(idx, x, y);
    });
    interaction.on(/** @type {any} */ ('dragstart'), () => {
      sync.hold = true;
      mosaics?.dragging(tview.selected, true);
    });
    interaction.on(/** @type {any} */ ('dragend'), () => {
      mosaics?.dragging(-1, false);
      sync.release();
    });
    map.addInteraction(interaction);
  } catch (err) {
    messages.show(`Dragging is unavailable: ${/** @type {Error} */ (err).message}`, 'error');
  }
  const nudges = new NudgeBuffer((idx, x, y) => {
    rebender?.end();
    sync.release();
    correct(idx, x, y);
  });
  const undo = () => sync.edit('undo', (base) => api.undo(base));
  const redo = () => sync.edit('redo', (base) => api.redo(base));
  $('#undo').addEventListener('click', undo);
  $('#redo').addEventListener('click', redo);
  document.addEventListener('keydown', (e) => {
    if (inField(e)) {
      return;
    }
    const s = shortcut(e);
    if (s) {
      e.preventDefault();
      nudges.flush();
      (s === 'undo' ? undo : redo)();
      return;
    }
    const off = nudgeOffset(e);
    const idx = tview.selected;
    if (off && idx >= 0 && rebender && (!rebender.active || rebender.idx === idx)) {
      e.preventDefault();
      if (!rebender.active) {
        sync.hold = true;
        rebender.begin(idx);
      }
      const at = tview.position(idx);
      const [x, y] = nudges.nudge(idx, [at[0], at[1]], off);
      rebender.moveTo(x, y);
    } else if (e.key === 'Escape' && idx >= 0 && !rebender?.active) {
      select(-1);
    }
  });

  // export
  $('#export').addEventListener('click', () => {
    const fmt = /** @type {HTMLSelectElement} */ ($('#export-format')).value;
    const original = /** @type {HTMLInputElement} */ ($('#export-original')).checked;
    const a = document.createElement('a');
    a.href = api.exportUrl(/** @type {any} */ (fmt), original);
    a.download = '';
    document.body.append(a);
    a.click();
    a.remove();
  });

  // mosaics (issue 4), when the module is there
  try {
    const m = await import('./mosaics.js');
    mosaics = new m.MosaicOverlay(map, tview, details, fullResolution, projection, loading);
    await mosaics.load();
  } catch (err) {
    mosaics = null;
    console.error(err);
    messages.show(`Mosaics unavailable: ${/** @type {Error} */ (err).message}`, 'error');
  }

  const handle = {
    map, view, projection, frame, fullResolution, extent, site, byId, layerList, readout,
    traverse: tview, basemaps, sync, rebender, nudges, toolbar, details, messages, loading,
    get mosaics() {
      return mosaics;
    },
    select, api, siteToLonLat: (/** @type {number} */ x, /** @type {number} */ y) =>
      siteToLonLat(frame, x, y), formatBoth,
  };
  /** @type {any} */ (window).rovermap = handle;
  document.body.dataset.ready = 'true';
  return handle;
}

start();
