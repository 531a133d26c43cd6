/**
 * @module places
 * Place names (`GET /api/places`): science targets and named features drawn as labelled icons
 * (paper II).  Decluttering drops labels, never symbols (issue 10 item 5): the icons are
 * obstacles that are always drawn (`declutterMode: 'obstacle'`), only overlapping labels are
 * left out, so all three of Gale's ChemCam targets show at every zoom; a label left out shows
 * while the pointer is over its icon ({@link hoverLabels}).
 */
import Feature from 'ol/Feature.js';
import Point from 'ol/geom/Point.js';
import VectorLayer from 'ol/layer/Vector.js';
import VectorSource from 'ol/source/Vector.js';
import { Style, Text, Fill, Stroke, RegularShape } from 'ol/style.js';

/** z-index of the place layer (above the traverse line, below tool marks). */
export const PLACES_Z = 2500;

/**
 * Icon per place kind: a triangle for targets, a circle-ish octagon for the rest.
 * @param {string} kind
 * @returns {RegularShape}
 */
function icon(kind) {
  const target = kind === 'target';
  return new RegularShape({
    points: target ? 3 : 8,
    radius: target ? 7 : 5,
    fill: new Fill({ color: target ? '#ff5252' : '#69f0ae' }),
    stroke: new Stroke({ color: '#000', width: 1 }),
    declutterMode: 'obstacle',
  });
}

/** @type {Object<string, RegularShape>} */
const icons = {};

/**
 * @param {import('ol/Feature.js').FeatureLike} f
 * @returns {Style}
 */
function placeStyle(f) {
  const kind = f.get('kind') || 'feature';
  icons[kind] ??= icon(kind);
  return new Style({
    image: icons[kind],
    text: new Text({
      text: f.get('name'),
      offsetY: -14,
      font: '600 12px system-ui, sans-serif',
      fill: new Fill({ color: '#fff' }),
      stroke: new Stroke({ color: 'rgba(0,0,0,0.85)', width: 3 }),
      overflow: true,
    }),
  });
}

/**
 * The label of the place under the pointer, drawn on top without decluttering (so a label
 * that decluttering left out shows on hover).
 * @param {import('ol/Map.js').default} map
 * @param {VectorLayer<VectorSource>} layer  The place layer.
 * @returns {VectorLayer<VectorSource>} The hover layer (added to the map).
 */
export function hoverLabels(map, layer) {
  const source = new VectorSource();
  const hover = new VectorLayer({
    source,
    zIndex: PLACES_Z + 1,
    style: (f) => new Style({
      text: new Text({
        text: f.get('name'),
        offsetY: -14,
        font: '600 12px system-ui, sans-serif',
        fill: new Fill({ color: '#ffeb3b' }),
        stroke: new Stroke({ color: 'rgba(0,0,0,0.9)', width: 3 }),
        overflow: true,
      }),
    }),
    properties: { id: 'place-hover' },
  });
  map.addLayer(hover);
  /** @type {import('ol/Feature.js').FeatureLike | null} */
  let current = null;
  map.on('pointermove', (e) => {
    if (e.dragging) {
      return;
    }
    /** @type {import('ol/Feature.js').FeatureLike | null} */
    let found = null;
    map.forEachFeatureAtPixel(e.pixel, (f) => {
      found = f;
      return true;
    }, { layerFilter: (l) => l === layer, hitTolerance: 3 });
    if (found === current) {
      return;
    }
    current = found;
    source.clear();
    if (found) {
      const f = /** @type {Feature} */ (found);
      source.addFeature(new Feature({ geometry: f.getGeometry()?.clone(), name: f.get('name') }));
    }
  });
  return hover;
}

/**
 * The place layer.
 * @param {import('./api/types.js').PlaceJson[]} places  `[{name, kind, x, y, lon, lat, props}]`.
 * @returns {VectorLayer<VectorSource>}
 */
export function placesLayer(places) {
  const features = places.map((p) => {
    const f = new Feature({ geometry: new Point([p.x, p.y]), name: p.name, kind: p.kind });
    f.set('place', p);
    return f;
  });
  return new VectorLayer({
    source: new VectorSource({ features }),
    style: placeStyle,
    zIndex: PLACES_Z,
    declutter: true,
    properties: { id: 'places', name: 'Place names', overlay: true,
      empty: features.length === 0 },
  });
}
