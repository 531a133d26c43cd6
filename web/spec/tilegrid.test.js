import { test } from 'node:test';
import assert from 'node:assert/strict';
import {
  resolutions, tileCounts, tileExtent, gridOptions, tileUrl, tileTemplate, entryTemplate,
  LEGACY_BUILD,
} from '../src/tilegrid.js';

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

test('tile URL templates carry the build (same as rovermap.layers.tile_url)', () => {
  // docs/api.md: /tiles/{layer}/{build}/{z}/{x}/{y}.{ext}, placeholders kept
  assert.equal(tileTemplate('mosaic-135', 'bs1x2k0ab12cd', 'webp'),
    '/tiles/mosaic-135/bs1x2k0ab12cd/{z}/{x}/{y}.webp');
  const layer = { id: 'base', info: { build: 'bs1x2k0ab12cd', ext: 'png' },
    tile_url: '/tiles/base/bs1x2k0ab12cd/{z}/{x}/{y}.png' };
  assert.equal(entryTemplate(layer), layer.tile_url);
  const mosaic = { layer_id: 'mosaic-3', info: { build: 'bt0000000abcd', ext: 'webp' } };
  assert.equal(tileUrl(entryTemplate(mosaic), 2, 0, 1), '/tiles/mosaic-3/bt0000000abcd/2/0/1.webp');
  // a pyramid made before build ids
  assert.equal(entryTemplate({ id: 'old', info: { ext: 'jpg' } }),
    `/tiles/old/${LEGACY_BUILD}/{z}/{x}/{y}.jpg`);
  // a rebuild is a new URL for every tile
  assert.notEqual(tileUrl(tileTemplate('a', 'b1111111', 'webp'), 0, 0, 0),
    tileUrl(tileTemplate('a', 'b2222222', 'webp'), 0, 0, 0));
});
