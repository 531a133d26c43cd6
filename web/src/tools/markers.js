/**
 * @module tools/markers
 * A vector layer for a tool's marks (query point, ruler end points and line).
 */
import VectorLayer from 'ol/layer/Vector.js';
import VectorSource from 'ol/source/Vector.js';
import { Style, Stroke, Fill, Circle } from 'ol/style.js';

/** z-index of tool marks: above every tile layer, the traverse and places. */
export const MARKS_Z = 3000;

/**
 * @param {string} color  CSS colour.
 * @returns {VectorLayer<VectorSource>}
 */
export function marksLayer(color) {
  return new VectorLayer({
    source: new VectorSource(),
    zIndex: MARKS_Z,
    style: new Style({
      stroke: new Stroke({ color, width: 2, lineDash: [6, 4] }),
      image: new Circle({
        radius: 5, fill: new Fill({ color }), stroke: new Stroke({ color: '#000', width: 1 }),
      }),
    }),
  });
}
