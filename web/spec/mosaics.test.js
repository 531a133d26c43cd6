import { test } from 'node:test';
import assert from 'node:assert/strict';

import { cullingFromUrl, hash, MovableTileGrid } from '../src/mosaics.js';
import { directTiles, drawList, meets, mosaicExtent, planTiles } from '../src/mosaics/planner.js';
import { ImageCache } from '../src/mosaics/images.js';
import { CompositeCache } from '../src/mosaics/composites.js';
import { DEFAULT_GRID, gridTileBounds } from '../src/overlay.js';

/** @typedef {import('../src/mosaics/planner.js').Mosaic} Mosaic */

/**
 * A 30 m square mosaic (600 px at 5 cm, 3 x 3 tiles at its finest level z = 2) at (x, y).
 * @param {number} point
 * @param {number} rank
 * @param {number[]} shift
 * @param {{visible?: boolean}} [o]
 * @returns {Mosaic}
 */
function mosaic(point, rank, shift, o = {}) {
  return {
    entry: {
      point, draw_order: rank, tile_url: `/tiles/m${point}/{z}/{x}/{y}.png`,
      info: { tile_size: 256, resolution: 0.05, max_zoom: 2, width: 600, height: 600,
        extent: [-15, -15, 15, 15] },
    },
    rank, shift, visible: o.visible ?? true, opacity: 1,
  };
}

/** 4 cm pixels: overlay level 13, mosaic level 2 (the finest). */
const VIEW = { extent: [-20, -20, 20, 20], resolution: 0.04 };
const NONE = { culling: false, only: -1, dragged: -1, plans: [] };

/**
 * @param {number} point
 * @param {number[][]} tiles  [[z, x, y], ...]
 */
const plan = (point, tiles) => ({ tiles: tiles.map(([z, x, y]) =>
  ({ point, z, x, y, url: `/tiles/m${point}/${z}/${x}/${y}.png` })) });

test('mosaics.js imports under node (no DOM needed to load it)', () => {
  assert.equal(typeof hash('a'), 'string');
  assert.notEqual(hash('a'), hash('b'));
  const g = new MovableTileGrid({ origin: [0, 10], resolutions: [1], tileSize: 256,
    extent: [0, 0, 10, 10] });
  assert.deepEqual(g.getExtent(), [0, 0, 10, 10]);
  assert.equal(g.setShift(2, 3), true);
  assert.equal(g.setShift(2, 3), false);
  assert.deepEqual(g.getExtent(), [2, 3, 12, 13]);
  assert.deepEqual(g.getOrigin(0), [2, 13]);
});

test('?overlay=off turns culling off', () => {
  assert.equal(cullingFromUrl(''), true);
  assert.equal(cullingFromUrl('?overlay=off'), false);
  assert.equal(cullingFromUrl('?overlay=0&x=1'), false);
  assert.equal(cullingFromUrl('?overlay=on'), true);
});

test('a mosaic is where its location is; boxes that only touch do not meet', () => {
  assert.deepEqual(mosaicExtent(mosaic(1, 0, [100, -50])), [85, -65, 115, -35]);
  assert.equal(meets([0, 0, 1, 1], [1, 0, 2, 1]), false);
  assert.equal(meets([0, 0, 1, 1], [0.5, 0.5, 2, 2]), true);
});

test('culling off: every tile in view of every shown mosaic, bottom first', () => {
  const a = mosaic(7, 1, [0, 0]);
  const b = mosaic(3, 0, [5, 0]);
  const list = drawList([a, b], VIEW, DEFAULT_GRID, NONE);
  // rank 0 (point 3) first: all 3 x 3 tiles of level 2 of each, none planned
  assert.equal(list.length, 18);
  assert.deepEqual([...new Set(list.map((t) => t.m.entry.point))], [3, 7]);
  assert.ok(list.every((t) => t.z === 2 && !t.planned));
  assert.equal(list[0].url, '/tiles/m3/2/0/0.png');
  // a narrower view: only the tiles meeting it
  const corner = drawList([a], { extent: [-15, 3, -3, 15], resolution: 0.04 }, DEFAULT_GRID,
    NONE);
  assert.deepEqual(corner.map((t) => [t.x, t.y]), [[0, 0]]);
});

test('the level follows the overlay grid resolution, not the view resolution', () => {
  const m = mosaic(1, 0, [0, 0]);
  // 0.11 m/px: overlay level 12 (0.08 m), so mosaic level 2 (at 0.11 m it would be 1)
  const at = (/** @type {number} */ resolution) => drawList([m], { extent: VIEW.extent,
    resolution }, DEFAULT_GRID, NONE).map((t) => [t.z, t.x, t.y]);
  assert.equal(at(0.11).length, 9);
  assert.ok(at(0.11).every(([z]) => z === 2));
  // 0.3 m/px: overlay level 10 (0.32 m), the coarsest mosaic level
  assert.deepEqual(at(0.3), [[0, 0, 0]]);
  assert.deepEqual(directTiles(m, VIEW.extent, 0.1).map((t) => t.z), [1, 1, 1, 1]);
});

test('hidden and out-of-view mosaics are not drawn nor planned', () => {
  const hidden = mosaic(1, 0, [0, 0], { visible: false });
  const far = mosaic(2, 1, [500, 500]);
  assert.deepEqual(drawList([hidden, far], VIEW, DEFAULT_GRID, NONE), []);
  assert.deepEqual(planTiles([hidden, far], VIEW, DEFAULT_GRID), []);
});

test('plans are asked for only where a shown mosaic is', () => {
  const m = mosaic(1, 0, [0, 0]);
  const wide = { extent: [-200, -200, 200, 200], resolution: 0.04 };
  const tiles = planTiles([m], wide, DEFAULT_GRID);
  assert.ok(tiles.length > 0);
  for (const [z, x, y] of tiles) {
    assert.equal(z, 13);
    assert.ok(meets(gridTileBounds(DEFAULT_GRID, z, x, y), mosaicExtent(m)));
  }
  // 30 m at 10.24 m a grid tile: at most 4 x 4 of the 40 x 40 in view
  assert.ok(tiles.length <= 16, String(tiles.length));
});

test('culling on: exactly the planned tiles, each once, by rank', () => {
  const a = mosaic(7, 0, [0, 0]);
  const b = mosaic(3, 1, [0, 0]);
  // two grid tiles' plans, both listing a tile of each; the top mosaic first in one of them
  const plans = [plan(3, [[2, 1, 1]]), plan(7, [[2, 0, 0], [2, 1, 1]])];
  plans[0].tiles.push(...plan(7, [[2, 0, 0]]).tiles);
  const list = drawList([a, b], VIEW, DEFAULT_GRID, { ...NONE, culling: true, plans });
  assert.deepEqual(list.map((t) => t.url), [
    '/tiles/m7/2/0/0.png', '/tiles/m7/2/1/1.png', '/tiles/m3/2/1/1.png']);
  assert.ok(list.every((t) => t.planned));
  // a planned tile of a hidden mosaic is not drawn; nothing planned: nothing drawn
  const hid = drawList([a, { ...b, visible: false }], VIEW, DEFAULT_GRID,
    { ...NONE, culling: true, plans });
  assert.deepEqual(hid.map((t) => t.m.entry.point), [7, 7]);
  assert.deepEqual(drawList([a, b], VIEW, DEFAULT_GRID, { ...NONE, culling: true }), []);
});

test('the dragged mosaic is drawn directly, on top, whatever the plans say', () => {
  const a = mosaic(7, 1, [0, 0]);
  const b = mosaic(3, 0, [2, 0]);
  const plans = [plan(7, [[2, 0, 0]]), plan(3, [[2, 1, 1]])];
  for (const culling of [true, false]) {
    const list = drawList([a, b], VIEW, DEFAULT_GRID, { ...NONE, culling, plans, dragged: 7 });
    const mine = list.filter((t) => t.m.entry.point === 7);
    assert.equal(mine.length, 9, String(culling));
    assert.ok(mine.every((t) => !t.planned));
    assert.deepEqual(list.slice(-9), mine); // on top
  }
});

test('"Show only this mosaic": that one alone, all its tiles', () => {
  const a = mosaic(7, 1, [0, 0]);
  const b = mosaic(3, 0, [2, 0]);
  const plans = [plan(3, [[2, 1, 1]])];
  const list = drawList([a, b], VIEW, DEFAULT_GRID, { ...NONE, culling: true, plans, only: 7 });
  assert.equal(list.length, 9);
  assert.ok(list.every((t) => t.m.entry.point === 7 && !t.planned));
  assert.deepEqual(drawList([a, b], VIEW, DEFAULT_GRID, { ...NONE, only: 99 }), []);
});

test('image cache: one request per URL, least recently used evicted, stale loads cancelled',
  async () => {
    /** @type {string[]} */
    const asked = [];
    /** @type {AbortSignal[]} */
    const signals = [];
    let changes = 0;
    const bitmap = /** @type {ImageBitmap} */ (/** @type {unknown} */ ({ close() {} }));
    const cache = new ImageCache(() => changes++, { capacity: 2, load: (url, signal) => {
      asked.push(url);
      signals.push(signal);
      return url === 'bad' ? Promise.reject(new Error('404')) : Promise.resolve(bitmap);
    } });
    cache.get('a');
    cache.get('b');
    cache.get('a');
    assert.deepEqual(asked, ['a', 'b']);
    assert.equal(cache.loading, 2);
    await new Promise((r) => setTimeout(r, 0));
    assert.equal(cache.loaded('a'), true);
    assert.equal(cache.peek('b'), bitmap);
    assert.equal(changes, 2);
    cache.get('bad');
    await new Promise((r) => setTimeout(r, 0));
    assert.equal(cache.get('bad').state, 'error');
    cache.get('c'); // still loading and not needed: cancelled by trim
    cache.trim(new Set(['bad']));
    assert.equal(signals[3].aborted, true);
    // c cancelled; then over capacity: b, the least recently used, goes
    assert.deepEqual([...cache.images.keys()], ['a', 'bad']);
    assert.equal(cache.peek('c'), null);
    assert.equal(cache.fetches, 4);
    assert.equal(cache.requested.size, 4);
  });

test('composite cache keeps the most recently used', () => {
  const cache = new CompositeCache(2);
  const c = (/** @type {string} */ k) => ({ ckey: k, res: 1, pr: 1,
    canvas: /** @type {HTMLCanvasElement} */ (/** @type {unknown} */ ({})) });
  cache.put('0/0/0', c('a'));
  cache.put('0/1/0', c('b'));
  cache.use('0/0/0');
  cache.put('0/2/0', c('c'));
  assert.equal(cache.size, 2);
  assert.equal(cache.get('0/1/0'), undefined);
  assert.equal(cache.get('0/0/0')?.ckey, 'a');
});
