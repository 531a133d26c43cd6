/**
 * @module mosaics/planner
 * What the mosaics layer draws in a frame, bottom first: a pure function of the mosaics (their
 * `/api/mosaics` entries, places, visibility, stack order), the view (extent, resolution) and
 * the server's overlay plans (paper III.C).  No OpenLayers, no DOM: node tests run it
 * (web/spec/mosaics.test.js).
 *
 * By default (culling on) the mosaic tiles drawn are exactly those the plans list, bottom first
 * (`planned: true`; a tile the pipeline skipped is never drawn).  Drawn directly instead (every
 * tile of the mosaic in view at the level the view needs, overlay.js `chooseLevel` at the
 * overlay grid's resolution):
 * - the mosaic being dragged (`dragged`), on top; the plans drawn are those without it;
 * - "Show only this mosaic" (`only`): that mosaic alone;
 * - every mosaic when culling is off: the reference rendering.
 *
 * Rotated mosaics (a correction with a heading: `rotation` degrees clockwise about the
 * location, mosaics/rotation.js) are left out of the server's plans (its culling works on
 * axis-aligned footprints; the overlay handler places them nowhere), so with culling on each
 * is drawn directly, above the planned (unrotated) ones, in stack order among themselves; the
 * plans under it are those of the mosaics below and above it alike, nothing culled by it.
 * Their footprints ({@link mosaicExtent}) are the boxes of the turned extents, and their tiles
 * in a box ({@link directTiles}) those whose turned footprint meets it.  Unrotated mosaics
 * take exactly the path they took before.
 */
import {
  chooseLevel, gridResolution, gridTileBounds, gridTilesIn, gridZ, mosaicTileBounds,
  mosaicTilesIn, unionPlans,
} from '../overlay.js';
import { tileUrl } from '../tilegrid.js';
import { rotatedBounds } from './rotation.js';

/**
 * @typedef {Object} MosaicEntry  One entry of `GET /api/mosaics`.
 * @property {number} point                           The traverse location.
 * @property {number} draw_order                      Stack order (larger: on top).
 * @property {import('../tilegrid.js').PyramidInfo} info  Its pyramid.json (extent relative
 *   to the location).
 * @property {string} tile_url                        `{z}/{x}/{y}` template.
 */

/**
 * @typedef {Object} Mosaic  One mosaic as a frame sees it.
 * @property {MosaicEntry} entry
 * @property {number} rank       Place in the stack, bottom first.
 * @property {number[]} shift    [x, y]: the location's current (corrected) position.
 * @property {boolean} visible   Shown at all ("Show only this mosaic" hides the others).
 * @property {number} opacity    1, or DRAG_OPACITY while dragged.
 * @property {number} [rotation] Degrees clockwise about the location (`shift`) it is drawn
 *   turned by (`GET /api/traverse` `mosaic_rotations`); 0 or absent: not rotated.
 */

/** @typedef {import('../overlay.js').Plan} Plan */

/**
 * @typedef {Object} DrawEntry  One mosaic tile to draw this frame.
 * @property {Mosaic} m
 * @property {number} z
 * @property {number} x
 * @property {number} y
 * @property {string} url
 * @property {boolean} [planned]  From the server's plans (drawn through composites).
 */

/**
 * @typedef {Object} View  The part of the map a frame fills.
 * @property {number[]} extent     [xmin, ymin, xmax, ymax], site metres.
 * @property {number} resolution   Metres per pixel.
 */

/**
 * @typedef {Object} Choice  How the frame draws.
 * @property {boolean} culling     Draw from the plans.
 * @property {number} only         "Show only this mosaic"'s location, or -1.
 * @property {number} dragged      The location being dragged, or -1.
 * @property {Plan[]} plans        The plans of {@link planTiles}' tiles (culling only).
 */

/**
 * Footprint of a mosaic at its current place: its pyramid's extent shifted by `shift`, and
 * for a rotated mosaic the bounding box of that extent turned about `shift`.
 * @param {Mosaic} m
 * @returns {number[]} [xmin, ymin, xmax, ymax]
 */
export function mosaicExtent(m) {
  const e = m.entry.info.extent;
  const [dx, dy] = m.shift;
  const box = [e[0] + dx, e[1] + dy, e[2] + dx, e[3] + dy];
  return m.rotation ? rotatedBounds(box, m.shift, m.rotation) : box;
}

/**
 * True when boxes a and b overlap (open intervals: touching is not meeting).
 * @param {number[]} a
 * @param {number[]} b
 * @returns {boolean}
 */
export function meets(a, b) {
  return a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3];
}

/**
 * The overlay-grid level and its resolution for a view.
 * @param {import('../overlay.js').Grid} grid
 * @param {number} resolution
 * @returns {{gz: number, mres: number}}
 */
function level(grid, resolution) {
  const gz = gridZ(grid, resolution);
  return { gz, mres: gridResolution(grid, gz) };
}

/**
 * The overlay-grid tiles whose plans a culled frame needs: those in view that some shown
 * unrotated mosaic meets (none before the mosaic list loads; rotated ones are not planned).
 * @param {Mosaic[]} mosaics
 * @param {View} view
 * @param {import('../overlay.js').Grid} grid
 * @returns {number[][]} [[z, x, y], ...]
 */
export function planTiles(mosaics, view, grid) {
  const ext = view.extent;
  const { gz } = level(grid, view.resolution);
  const boxes = mosaics.filter((m) => m.visible && !m.rotation).map(mosaicExtent)
    .filter((e) => meets(e, ext));
  if (!boxes.length) {
    return [];
  }
  return gridTilesIn(grid, gz, ext).filter(([z, x, y]) => {
    const b = gridTileBounds(grid, z, x, y);
    return boxes.some((e) => meets(e, b));
  });
}

/**
 * Every tile of mosaic `m` in box `b` at the level for map resolution `mres`.  A rotated
 * mosaic: the tiles in the box of `b` turned back about the location, kept where their own
 * turned footprint's box meets `b` (a superset of the tiles whose turned footprint does).
 * @param {Mosaic} m
 * @param {number[]} b
 * @param {number} mres
 * @returns {DrawEntry[]}
 */
export function directTiles(m, b, mres) {
  const info = m.entry.info;
  const [px, py] = m.shift;
  const mz = chooseLevel(info, mres);
  const rot = m.rotation;
  const tiles = rot ? mosaicTilesIn(info, px, py, mz, rotatedBounds(b, m.shift, -rot))
    .filter(([z, x, y]) => meets(rotatedBounds(mosaicTileBounds(info, px, py, z, x, y),
      m.shift, rot), b))
    : mosaicTilesIn(info, px, py, mz, b);
  return tiles.map(([z, x, y]) => ({ m, z, x, y, url: tileUrl(m.entry.tile_url, z, x, y) }));
}

/**
 * What to draw in a frame, bottom first.
 * @param {Mosaic[]} mosaics  In any order (drawn by rank).
 * @param {View} view
 * @param {import('../overlay.js').Grid} grid  The overlay grid (the level drawn follows it).
 * @param {Choice} choice
 * @returns {DrawEntry[]}
 */
export function drawList(mosaics, view, grid, choice) {
  const ext = view.extent;
  const { mres } = level(grid, view.resolution);
  const shown = (/** @type {Mosaic | undefined} */ m) => !!m && m.visible &&
    meets(mosaicExtent(m), ext);
  /** @type {Map<number, Mosaic>} */
  const byPoint = new Map(mosaics.map((m) => [m.entry.point, m]));
  if (choice.only >= 0) {
    const m = byPoint.get(choice.only);
    return m && shown(m) ? directTiles(m, ext, mres) : [];
  }
  /** @type {DrawEntry[]} */
  const out = [];
  if (choice.culling) {
    const rank = (/** @type {number} */ p) => byPoint.get(p)?.rank ?? -1;
    for (const t of unionPlans(choice.plans, rank)) {
      const m = byPoint.get(t.point);
      if (m && t.point !== choice.dragged && m.visible && !m.rotation) {
        out.push({ m, z: t.z, x: t.x, y: t.y, url: t.url, planned: true });
      }
    }
    // rotated mosaics are not in the plans: directly, above them, in stack order
    const turned = mosaics.filter((m) => m.rotation && m.entry.point !== choice.dragged &&
      shown(m)).sort((a, b) => a.rank - b.rank);
    for (const m of turned) {
      out.push(...directTiles(m, ext, mres));
    }
  } else {
    const sorted = [...mosaics].sort((a, b) => a.rank - b.rank);
    for (const m of sorted) {
      if (m.entry.point !== choice.dragged && shown(m)) {
        out.push(...directTiles(m, ext, mres));
      }
    }
  }
  const dm = byPoint.get(choice.dragged);
  if (dm && shown(dm)) {
    out.push(...directTiles(dm, ext, mres));
  }
  return out;
}
