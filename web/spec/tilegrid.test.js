import { test } from 'node:test';
import assert from 'node:assert/strict';
import { resolutions, tileCounts, tileExtent, gridOptions, tileUrl } from '../src/tilegrid.js';

// 1000 x 600 px at 0.5 m/px, max_zoom 2: levels of 250x150, 500x300, 1000x600 px.
const info = { tile_size: 256, width: 1000, height: 600, max_zoom: 2, resolution: 0.5,
  extent: [100, 200, 600, 500] };

test('resolutions double per level towards z = 0', () => {
  assert.deepEqual(resolutions(info), [2, 1, 0.5]);
});

test('tile counts per level (ceil of ceil)', () => {
  assert.deepEqual(tileCounts(info, 0), { cols: 1, rows: 1 });
  assert.deepEqual(tileCounts(info, 1), { cols: 2, rows: 2 });
  assert.deepEqual(tileCounts(info, 2), { cols: 4, rows: 3 });
});

test('tile extents count from the top-left corner, y down', () => {
  assert.deepEqual(tileExtent(info, 2, 0, 0), [100, 372, 228, 500]);
  assert.deepEqual(tileExtent(info, 2, 1, 1), [228, 244, 356, 372]);
  assert.deepEqual(tileExtent(info, 0, 0, 0), [100, -12, 612, 500]);
});

test('a shifted pyramid (mosaic) moves its tiles', () => {
  assert.deepEqual(tileExtent(info, 2, 0, 0, 10, -20), [110, 352, 238, 480]);
  const g = gridOptions(info, 10, -20);
  assert.deepEqual(g.origin, [110, 480]);
  assert.deepEqual(g.extent, [110, 180, 610, 480]);
});

test('gridOptions for OpenLayers', () => {
  const g = gridOptions(info);
  assert.deepEqual(g, { origin: [100, 500], resolutions: [2, 1, 0.5], tileSize: 256,
    extent: [100, 200, 600, 500] });
});

test('tileUrl fills the template', () => {
  assert.equal(tileUrl('/tiles/base/{z}/{x}/{y}.webp', 3, 4, 5), '/tiles/base/3/4/5.webp');
});
