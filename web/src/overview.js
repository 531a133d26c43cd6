/**
 * @module overview
 * The thumbnail of the whole site in the upper left (paper II): the bottom image layer, scaled
 * down, with a yellow rectangle showing the main view.  Dragging the rectangle pans the main
 * view at a fixed zoom (OpenLayers' OverviewMap moves the box; styles in index.html).
 */
import OverviewMap from 'ol/control/OverviewMap.js';
import View from 'ol/View.js';
import TileLayer from 'ol/layer/Tile.js';

/** Overview thumbnail size in CSS pixels (also in index.html). */
export const OVERVIEW_SIZE = 180;

/**
 * @param {import('ol/source/XYZ.js').default} source  The bottom image layer's tile source.
 * @param {import('ol/proj/Projection.js').default} projection
 * @param {number[]} extent  Site extent, metres.
 * @returns {OverviewMap}
 */
export function overviewMap(source, projection, extent) {
  const span = Math.max(extent[2] - extent[0], extent[3] - extent[1]);
  // A fixed view showing the whole site: min = max resolution, so the control never rezooms.
  const res = (span / (OVERVIEW_SIZE - 8)) * 1.02;
  const view = new View({
    projection,
    center: [(extent[0] + extent[2]) / 2, (extent[1] + extent[3]) / 2],
    resolution: res,
    minResolution: res,
    maxResolution: res,
    constrainResolution: false,
  });
  const ov = new OverviewMap({
    className: 'ol-overviewmap rm-overview',
    layers: [new TileLayer({ source })],
    collapsed: false,
    collapsible: false,
    rotateWithView: false,
    view,
  });
  // Keep the thumbnail centred on the site whatever the main view does.
  const centre = view.getCenter();
  view.on('change:center', () => {
    const c = view.getCenter();
    if (centre && c && (c[0] !== centre[0] || c[1] !== centre[1])) {
      view.setCenter(centre);
    }
  });
  return ov;
}
