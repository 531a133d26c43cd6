/**
 * @module main
 * The map page's composition root: fetch the site and its layers, build the map, its controls
 * and tools, the traverse and the editing machinery, and wire them to the page's elements
 * (index.html).  `window.rovermap` exposes the parts for tests and debugging.
 *
 * {@link start} runs small named set-up steps in order, each taking what the earlier ones
 * made and returning what it makes; a new part of the page is one more step (a function
 * here, or one exported by its own module) and one line in `start`.
 */
import ScaleLine from 'ol/control/ScaleLine.js';
import { useGroundScale } from './scalebar.js';
import { graticuleLayer } from './graticule.js';
import * as api from './api/client.js';
import { makeFrame, siteToLonLat } from './coords.js';
import { createMap } from './map.js';
import { tileLayer, LayerList, bottomFirst } from './layers.js';
import { overviewMap } from './overview.js';
import { ZoomReadout } from './zoomreadout.js';
import { placesLayer, hoverLabels } from './places.js';
import { TraverseView } from './traverse.js';
import { StillGroup } from './still.js';
import { DetailsPanel } from './details.js';
import { ProposalsController } from './proposals.js';
import { Toolbar } from './tools/toolbar.js';
import { QueryTool } from './tools/query.js';
import { RulerTool } from './tools/ruler.js';
import { attachProfile } from './tools/profile.js';
import { BuildProgress, Messages, pointerReadout } from './status.js';
import { LoadingIndicator } from './loading.js';
import { Sync } from './sync.js';
import { followLayers } from './layersync.js';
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

/**
 * @typedef {Object} Status  The page's message line and loading indicator.
 * @property {Messages} messages
 * @property {LoadingIndicator} loading
 * @property {(what: string, err: unknown) => void} fail  Show "Could not <what>: <error>".
 */

/**
 * @typedef {Object} Site  `GET /api/site` and `GET /api/layers`, and what follows from them.
 * @property {import('./api/types.js').Site} site
 * @property {import('./api/types.js').LayerEntry[]} entries  The layers, top first (as /api/layers).
 * @property {import('./api/types.js').LayerEntry | undefined} bottom  The bottom image layer
 *   (its resolution is 100 %), if any.
 * @property {import('./coords.js').Frame} frame
 * @property {number[]} extent
 * @property {number} fullResolution  Metres per pixel at 100 %.
 */

/**
 * @typedef {Object} MapParts  The map and its basemap layers and controls.
 * @property {import('ol/Map.js').default} map
 * @property {import('ol/View.js').default} view
 * @property {import('ol/proj/Projection.js').default} projection
 * @property {Map<string, ReturnType<typeof tileLayer>>} byId  Basemap layers by id.
 * @property {StillGroup} basemaps
 * @property {LayerList} layerList
 * @property {ZoomReadout} readout
 */

/**
 * @typedef {Object} Traverse  The traverse, its details panel and the shared edit state.
 * @property {TraverseView} tview
 * @property {DetailsPanel} details
 * @property {Sync} sync
 * @property {(idx: number) => void} select  Select location idx (-1: none).
 * @property {(idx: number, x: number, y: number) => Promise<boolean>} correct  Move a location.
 * @property {{current: import('./mosaics.js').MosaicOverlay | null}} mosaics  Set by
 *   {@link addMosaics} (the traverse's callbacks redraw them).
 */

/**
 * @typedef {Object} Editing  Dragging and nudging locations.
 * @property {import('./drag.js').Rebender | null} rebender  Null when drag.js is unavailable.
 * @property {NudgeBuffer} nudges
 */

/**
 * The message line and loading indicator.
 * @returns {Status}
 */
function statusStep() {
  const messages = new Messages($('#message'));
  const loading = new LoadingIndicator($('#loading'));
  const fail = (/** @type {string} */ what, /** @type {unknown} */ err) =>
    messages.show(`Could not ${what}: ${err instanceof Error ? err.message : String(err)}`,
      'error');
  return { messages, loading, fail };
}

/**
 * Fetch the site and its layers; name the page.
 * @param {Status} status
 * @returns {Promise<Site | null>}  Null when the site could not be loaded (shown).
 */
async function loadSite(status) {
  status.loading.job('site', true);
  /** @type {[import('./api/types.js').Site, import('./api/types.js').LayerEntry[]]} */
  let got;
  try {
    got = await Promise.all([api.getSite(), api.getLayers()]);
  } catch (err) {
    status.fail('load the site', err);
    return null;
  } finally {
    status.loading.job('site', false);
  }
  const [site, entries] = got;
  $('#site-name').textContent = site.name;
  document.title = `${site.name} — rovermap`;
  const extent = site.extent;
  const stack = bottomFirst(entries); // /api/layers lists them top first
  const bottom = stack.find((l) => l.kind === 'image') ?? stack[0];
  const fullResolution = bottom
    ? bottom.info.resolution
    : Math.max(extent[2] - extent[0], extent[3] - extent[1]) / 1024;
  return { site, entries, bottom, frame: makeFrame(site.frame), extent, fullResolution };
}

/**
 * The map, its basemap layers, the overview, scale line, zoom readout and layer list.
 * @param {Site} s
 * @param {Status} status
 * @returns {MapParts}
 */
function buildMap(s, status) {
  const { map, view, projection } = createMap({ target: $('#map'), extent: s.extent,
    fullResolution: s.fullResolution });
  /** @type {Map<string, ReturnType<typeof tileLayer>>} */
  const byId = new Map();
  const basemaps = new StillGroup();
  for (const e of bottomFirst(s.entries)) {
    const layer = tileLayer(e, projection, basemaps);
    byId.set(e.id, layer);
    const source = layer.getSource();
    if (source) {
      status.loading.watch(source);
    }
    map.addLayer(layer);
  }
  const bottomSource = s.bottom ? byId.get(s.bottom.id)?.getSource() : null;
  if (bottomSource) {
    map.addControl(overviewMap(bottomSource, projection, s.extent));
  }
  useGroundScale(projection, s.frame); // the bar reads ground metres (scalebar.js)
  map.addControl(new ScaleLine({ units: 'metric', minWidth: 96, className: 'ol-scale-line' }));
  const readout = new ZoomReadout({ fullResolution: s.fullResolution });
  map.addControl(readout);
  const layerList = new LayerList($('#layers'), s.entries, byId,
    (m) => status.messages.show(m, 'error'));
  layerList.watch(map); // the traverse, locations, reference, places, mosaics (layers.js)
  map.addLayer(graticuleLayer(s.frame, { visible: !s.bottom })); // lat/lon grid (graticule.js)
  return { map, view, projection, byId, basemaps, layerList, readout };
}

/**
 * Place names.
 * @param {MapParts} m
 * @param {Status} status
 */
async function addPlaces(m, status) {
  try {
    const places = placesLayer(await api.getPlaces());
    m.map.addLayer(places);
    hoverLabels(m.map, places); // a label decluttering left out shows on hover (places.js)
  } catch (err) {
    status.fail('load place names', err);
  }
}

/**
 * The traverse, the details panel, the shared edit state (Sync) and selection.
 * @param {Site} s
 * @param {MapParts} m
 * @param {Status} status
 * @returns {Promise<Traverse>}
 */
async function addTraverse(s, m, status) {
  const tview = new TraverseView(m.map, s.fullResolution);
  /** @type {Traverse['mosaics']} */
  const mosaics = { current: null };
  let mosaicsVersion = s.site.mosaics_version;
  /** @type {DetailsPanel | null} */
  let panel = null;
  /** Where the details panel's location was drawn when it was last fetched. */
  let detailsAt = '';
  const drawnAt = (/** @type {number} */ idx) => {
    const c = tview.data?.corrected;
    return c ? `${idx}:${c[2 * idx]}:${c[2 * idx + 1]}` : '';
  };
  const showDetails = async (/** @type {number} */ idx) => {
    detailsAt = drawnAt(idx);
    try {
      const loc = await api.getLocation(idx);
      if (tview.selected === idx) {
        panel?.show(loc);
      }
    } catch (err) {
      status.fail(`load location ${idx}`, err);
    }
  };
  const sync = new Sync({
    view: tview, messages: status.messages, loading: status.loading,
    onReload: () => {
      // a team's edits elsewhere leave most locations where they were: refetch the details
      // only when the selected one moved (its history changes only then)
      if (tview.selected >= 0 && drawnAt(tview.selected) !== detailsAt) {
        showDetails(tview.selected);
      }
      mosaics.current?.update();
    },
    onStream: (v) => {
      if (mosaics.current && v.mosaics_version !== undefined &&
          v.mosaics_version !== mosaicsVersion) {
        mosaicsVersion = v.mosaics_version;
        mosaics.current.load();
      }
    },
  });
  sync.traverseVersion = s.site.traverse_version ?? -1;
  const select = (/** @type {number} */ idx) => {
    tview.select(idx);
    if (idx >= 0) {
      showDetails(idx);
    } else {
      panel?.hide();
    }
    mosaics.current?.update();
  };
  /** @type {Traverse['correct']} */
  const correct = (idx, x, y) =>
    sync.edit(`your correction of location ${idx}`, (base) => api.postCorrection(idx, x, y, base));
  const details = new DetailsPanel($('#details'), s.frame, {
    move: (idx, x, y) => correct(idx, x, y),
    reset: (idx) => sync.edit(`the reset of location ${idx}`,
      (base) => api.resetCorrection(idx, base)),
    showOnly: () => mosaics.current?.update(),
    order: async (idx, where) => {
      try {
        await api.setMosaicOrder(idx, where);
        await mosaics.current?.load();
      } catch (err) {
        status.fail('reorder the mosaic', err);
      }
    },
    close: () => select(-1),
  });
  panel = details;
  details.proposals = new ProposalsController(m.map, sync, status.fail,
    () => tview.selected >= 0 && showDetails(tview.selected));
  details.proposals.load();
  await sync.reload();
  sync.subscribe();
  return { tview, details, sync, select, correct, mosaics };
}

/**
 * The toolbar and its tools; a click selects a location when no tool takes it; the pointer
 * readout.
 * @param {Site} s
 * @param {MapParts} m
 * @param {Traverse} t
 * @param {Status} status
 * @returns {Toolbar}
 */
function addTools(s, m, t, status) {
  const toolbar = new Toolbar($('#tools'), m.map, s.extent);
  toolbar.addTool(new QueryTool(m.map, s.frame, $('#query-result'),
    (msg) => status.messages.show(msg, 'error')));
  const ruler = new RulerTool(m.map, s.frame, $('#ruler-result'));
  toolbar.addTool(ruler);
  attachProfile(ruler, $('#profile-result'));
  m.map.on('singleclick', (e) => {
    if (!toolbar.click(e.coordinate)) {
      t.select(t.tview.hit(e.coordinate));
    }
  });
  pointerReadout(m.map, s.frame, $('#pointer'));
  return toolbar;
}

/**
 * Drag (drag.js needs fabric.js; without it the map still works), nudge with the arrow keys,
 * undo/redo buttons and shortcuts, Escape to deselect.
 * @param {MapParts} m
 * @param {Traverse} t
 * @param {Status} status
 * @returns {Promise<Editing>}
 */
async function addEditing(m, t, status) {
  const { tview, sync, correct } = t;
  /** @type {import('./drag.js').Rebender | null} */
  let rebender = null;
  try {
    const drag = await import('./drag.js');
    const rb = new drag.Rebender(tview);
    rebender = rb;
    m.map.addInteraction(new drag.LocationDrag(tview, rb, (idx, x, y) => {
      sync.release();
      correct(idx, x, y);
    }, (on) => {
      if (on) {
        sync.hold = true;
        t.mosaics.current?.dragging(tview.selected, true);
      } else {
        t.mosaics.current?.dragging(-1, false);
        sync.release();
      }
    }));
  } catch (err) {
    status.messages.show(`Dragging is unavailable: ${err instanceof Error ? err.message : err}`,
      'error');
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
      t.select(-1);
    }
  });
  return { rebender, nudges };
}

/** The export button: download the traverse in the chosen format. */
function addExport() {
  $('#export').addEventListener('click', () => {
    const fmt = /** @type {HTMLSelectElement} */ ($('#export-format')).value;
    const original = /** @type {HTMLInputElement} */ ($('#export-original')).checked;
    const a = document.createElement('a');
    a.href = api.exportUrl(/** @type {Parameters<typeof api.exportUrl>[0]} */ (fmt), original);
    a.download = '';
    document.body.append(a);
    a.click();
    a.remove();
  });
}

/**
 * The Navcam mosaics (issue 4), when the module is there: sets `t.mosaics.current`.
 * @param {Site} s
 * @param {MapParts} m
 * @param {Traverse} t
 * @param {Status} status
 */
async function addMosaics(s, m, t, status) {
  try {
    const mod = await import('./mosaics.js');
    const mosaics = new mod.MosaicOverlay(m.map, t.tview, t.details, s.fullResolution,
      m.projection, status.loading);
    t.mosaics.current = mosaics;
    await mosaics.load();
  } catch (err) {
    t.mosaics.current = null;
    console.error(err);
    status.messages.show(`Mosaics unavailable: ${err instanceof Error ? err.message : err}`,
      'error');
  }
}

/**
 * Build the page: the set-up steps, in order.  A new step is one line here (pass it what it
 * needs from `status`, `s`, `m`, `t`; expose its result by adding it to `publish`'s last
 * argument).
 */
export async function start() {
  const status = statusStep();
  const s = await loadSite(status);
  if (!s) {
    return null;
  }
  const m = buildMap(s, status);
  new BuildProgress($('#statusbar'), api.getSite).show(s.site.demo_progress); // demo build
  await addPlaces(m, status);
  const t = await addTraverse(s, m, status);
  const layersync = followLayers({ ...m, entries: s.entries, // rebuilt layers (layersync.js)
    version: s.site.layers_version ?? -1, sync: t.sync, fetchLayers: api.getLayers,
    watch: (src) => status.loading.watch(src), onError: (e) => status.fail('reload layers', e) });
  const toolbar = addTools(s, m, t, status);
  const editing = await addEditing(m, t, status);
  addExport();
  await addMosaics(s, m, t, status);
  return publish(s, m, t, toolbar, editing, status, { layersync });
}

/**
 * `window.rovermap` (tests, debugging) and `body[data-ready]`.
 * @param {Site} s
 * @param {MapParts} m
 * @param {Traverse} t
 * @param {Toolbar} toolbar
 * @param {Editing} editing
 * @param {Status} status
 * @template {Object<string, unknown>} E
 * @param {E} extra  Later steps' parts, exposed under their names (e.g. `{proposals}`).
 */
function publish(s, m, t, toolbar, editing, status, extra) {
  const { frame } = s;
  const handle = {
    ...m, frame, fullResolution: s.fullResolution, extent: s.extent, site: s.site,
    traverse: t.tview, sync: t.sync, details: t.details, select: t.select, ...editing, toolbar,
    messages: status.messages, loading: status.loading,
    get mosaics() {
      return t.mosaics.current;
    },
    api, siteToLonLat: (/** @type {number} */ x, /** @type {number} */ y) =>
      siteToLonLat(frame, x, y), formatBoth, ...extra,
  };
  /** @type {Window & {rovermap?: typeof handle}} */ (window).rovermap = handle;
  document.body.dataset.ready = 'true';
  return handle;
}

start();
