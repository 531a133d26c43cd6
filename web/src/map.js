/**
 * @module map
 * The map, its 'site' projection and view, and the navigation interactions of paper section II:
 * pan by click-and-drag, wheel/touchpad zoom about the pointer, right-click-and-drag a
 * rectangle to zoom to fit it.
 */
import Map from 'ol/Map.js';
import View from 'ol/View.js';
import Projection from 'ol/proj/Projection.js';
import { addProjection } from 'ol/proj.js';
import { defaults as defaultInteractions } from 'ol/interaction/defaults.js';
import DragZoom from 'ol/interaction/DragZoom.js';
import DragPan from 'ol/interaction/DragPan.js';

/** How far the view may zoom in, as a multiple of the basemap's full resolution (6400 %). */
export const MAX_ZOOM_FACTOR = 64;

/**
 * The 'site' projection: site-frame metres, x east, y north.
 * @param {number[]} extent  [xmin, ymin, xmax, ymax] from `GET /api/site`.
 * @returns {Projection}
 */
export function siteProjection(extent) {
  const projection = new Projection({ code: 'site', units: 'm', extent, global: false });
  addProjection(projection);
  return projection;
}

/**
 * True for a pointer event of the right mouse button (the DragZoom condition).
 * @param {import('ol/MapBrowserEvent.js').default<KeyboardEvent | PointerEvent | WheelEvent>} e
 * @returns {boolean}
 */
export function rightButton(e) {
  const oe = /** @type {PointerEvent} */ (e.originalEvent);
  return oe.button === 2 || (oe.buttons & 2) === 2;
}

/**
 * @typedef {Object} MapOptions
 * @property {HTMLElement} target        The map element.
 * @property {number[]} extent           The site extent, metres.
 * @property {number} fullResolution     Bottom image layer's metres per pixel (100 %).
 */

/**
 * Create the map with its view fitted to the site.
 * @param {MapOptions} options
 * @returns {{map: Map, view: View, projection: Projection}}
 */
export function createMap({ target, extent, fullResolution }) {
  const projection = siteProjection(extent);
  const span = Math.max(extent[2] - extent[0], extent[3] - extent[1]);
  const view = new View({
    projection,
    center: [(extent[0] + extent[2]) / 2, (extent[1] + extent[3]) / 2],
    resolution: fullResolution,
    minResolution: fullResolution / MAX_ZOOM_FACTOR,
    maxResolution: Math.max(span / 32, fullResolution * 100),
    constrainResolution: false,
    smoothResolutionConstraint: false,
    enableRotation: false, // north up: bearings and the mosaics' placement assume it
  });
  const dragZoom = new DragZoom({ condition: rightButton, duration: 150, className: 'rm-dragzoom' });
  const map = new Map({
    target,
    view,
    controls: [],
    // no kinetic panning: the view stops where the pointer lets go (cm-level work)
    interactions: defaultInteractions({ shiftDragZoom: false, dragPan: false })
      .extend([new DragPan(), dragZoom]),
  });
  // The right button draws the zoom rectangle: no context menu over the map.
  map.getViewport()?.addEventListener('contextmenu', (e) => e.preventDefault());
  view.fit(extent, { size: map.getSize() || undefined });
  return { map, view, projection };
}
