import { test } from 'node:test';
import assert from 'node:assert/strict';
import {
  DEFAULT_GRID, PlanCache, chooseLevel, gridResolution, gridTileBounds, gridTilesIn, gridZ,
  mosaicTileBounds, mosaicTilesIn, unionPlans,
} from '../src/overlay.js';

test('the default grid is the server\'s: 1 cm at z = 15, tile 16384 starts at 0', () => {
  assert.equal(gridResolution(DEFAULT_GRID, 15), 0.01);
  assert.deepEqual(gridTileBounds(DEFAULT_GRID, 15, 16384, 16384).map((v) => +v.toFixed(9)),
    [0, -2.56, 2.56, 0]);
});

test('grid level is the nearest in log scale, clipped', () => {
  assert.equal(gridZ(DEFAULT_GRID, 0.01), 15);
  assert.equal(gridZ(DEFAULT_GRID, 0.5), 9); // 0.64 m (log2 ratio 9.36)
  assert.equal(gridZ(DEFAULT_GRID, 0.4), 10); // 0.32 m (9.68)
  assert.equal(gridZ(DEFAULT_GRID, 0.013), 15);
  assert.equal(gridZ(DEFAULT_GRID, 1e6), 0);
  assert.equal(gridZ(DEFAULT_GRID, 1e-9), 20);
});

test('grid tiles meeting a box; touching edges do not count', () => {
  const t = gridTilesIn(DEFAULT_GRID, 15, [0, -2.56, 2.56, 0]);
  assert.deepEqual(t, [[15, 16384, 16384]]);
  assert.equal(gridTilesIn(DEFAULT_GRID, 15, [-1, -1, 1, 1]).length, 4);
});

test('mosaic level as the server\'s choose_level (finer)', () => {
  const info = { resolution: 0.01, max_zoom: 4 };
  assert.deepEqual([0.005, 0.01, 0.015, 0.02, 0.04, 1.0].map((m) => chooseLevel(info, m)),
    [4, 4, 4, 3, 2, 0]);
});

const info = { extent: [-15, -15, 15, 15], resolution: 0.04, max_zoom: 2, tile_size: 256,
  width: 750, height: 750 };

test('mosaic tile footprints follow the location', () => {
  assert.deepEqual(mosaicTileBounds(info, 0, 0, 2, 1, 0).map((v) => +v.toFixed(6)),
    [-4.76, 4.76, 5.48, 15]);
  assert.deepEqual(mosaicTileBounds(info, 10, -5, 2, 1, 0).map((v) => +v.toFixed(6)),
    [5.24, -0.24, 15.48, 10]);
});

test('mosaic tiles in a box, clipped to the pyramid', () => {
  assert.deepEqual(mosaicTilesIn(info, 0, 0, 2, [-1, -1, 1, 1]), [[2, 1, 1]]);
  assert.deepEqual(mosaicTilesIn(info, 0, 0, 0, [-100, -100, 100, 100]), [[0, 0, 0]]);
  assert.equal(mosaicTilesIn(info, 0, 0, 2, [-100, -100, 100, 100]).length, 9);
  assert.deepEqual(mosaicTilesIn(info, 0, 0, 2, [20, 20, 30, 30]), []);
});

test('the union of plans is in stack order, each tile once', () => {
  const t = (point, x) => ({ point, z: 0, x, y: 0, url: `/tiles/m${point}/0/${x}/0.png` });
  const a = { tiles: [t(1, 0), t(3, 0)] };
  const b = { tiles: [t(2, 1), t(3, 0), t(3, 1)] };
  const rank = (p) => ({ 1: 0, 2: 1, 3: 2 })[p];
  assert.deepEqual(unionPlans([a, b], rank).map((e) => e.url),
    ['/tiles/m1/0/0/0.png', '/tiles/m2/0/1/0.png', '/tiles/m3/0/0/0.png', '/tiles/m3/0/1/0.png']);
});

test('plan cache: one request per tile per version, stale plans kept, moved-off aborted',
  async () => {
    const calls = [];
    const resolvers = new Map();
    const fetchPlan = (z, x, y, signal) => new Promise((resolve, reject) => {
      calls.push(`${z}/${x}/${y}`);
      resolvers.set(`${z}/${x}/${y}`, resolve);
      signal.addEventListener('abort', () => reject(Object.assign(new Error('aborted'),
        { name: 'AbortError' })));
    });
    let changes = 0;
    const c = new PlanCache(fetchPlan, () => changes++);
    c.setVersion('v1');
    assert.equal(c.want([[1, 0, 0], [1, 1, 0]]).complete, false);
    c.want([[1, 0, 0], [1, 1, 0]]);
    assert.deepEqual(calls, ['1/0/0', '1/1/0']);
    resolvers.get('1/0/0')({ tiles: [{ point: 1 }] });
    await new Promise((r) => setTimeout(r, 0));
    assert.equal(changes, 1);
    // the view moves on: 1/1/0 is aborted, 1/0/0 is cached
    const r = c.want([[1, 0, 0]]);
    assert.equal(r.complete, true);
    assert.equal(r.plans.length, 1);
    assert.equal(c.pending.size, 0);
    assert.equal(calls.length, 2);
    // new version: the stale plan is still given while the new one loads
    c.setVersion('v2');
    const s = c.want([[1, 0, 0]]);
    assert.equal(s.complete, false);
    assert.equal(s.plans.length, 1);
    assert.equal(calls.length, 3);
    c.want([[1, 0, 0]]);
    assert.equal(calls.length, 3);
    assert.equal(c.errors, 0);
  });

test('plan cache: a failed request is not retried within its version', async () => {
  let n = 0;
  const c = new PlanCache(() => {
    n++;
    return Promise.reject(new Error('boom'));
  }, () => {});
  const orig = console.error;
  console.error = () => {};
  try {
    c.setVersion('a');
    c.want([[0, 0, 0]]);
    await new Promise((r) => setTimeout(r, 0));
    c.want([[0, 0, 0]]);
    assert.equal(n, 1);
    assert.equal(c.errors, 1);
    c.setVersion('b');
    c.want([[0, 0, 0]]);
    assert.equal(n, 2);
  } finally {
    console.error = orig;
  }
});

test('plan cache while dragging: the plan without the dragged mosaic, where it drew it',
  async () => {
    const calls = [];
    const plans = {
      '1/0/0': { tiles: [{ point: 4 }, { point: 7 }] },   // draws 7, the dragged one
      '1/1/0': { tiles: [{ point: 4 }] },                 // does not: no "without" plan
      '1/0/0/w7': { tiles: [{ point: 3 }, { point: 4 }] },
    };
    const fetchPlan = (z, x, y, signal, without) => {
      const key = `${z}/${x}/${y}${without >= 0 ? `/w${without}` : ''}`;
      calls.push(key);
      return Promise.resolve(plans[key]);
    };
    const c = new PlanCache(fetchPlan, () => {});
    c.setVersion('v1');
    c.want([[1, 0, 0], [1, 1, 0]]);
    await new Promise((r) => setTimeout(r, 0));
    assert.deepEqual(calls, ['1/0/0', '1/1/0']);
    // dragging 7: asked for where 7 was drawn; the ordinary plan is drawn meanwhile
    let r = c.want([[1, 0, 0], [1, 1, 0]], 7);
    assert.deepEqual(calls, ['1/0/0', '1/1/0', '1/0/0/w7']);
    assert.equal(r.complete, false);
    assert.deepEqual(r.plans.map((p) => p.tiles.length), [2, 1]);
    await new Promise((rs) => setTimeout(rs, 0));
    r = c.want([[1, 0, 0], [1, 1, 0]], 7);
    assert.equal(r.complete, true);
    assert.deepEqual(r.plans[0], plans['1/0/0/w7']);
    assert.equal(calls.length, 3, 'one request per tile and drag');
    // the drop makes a new version: the "without" plans are gone, never drawn stale
    c.setVersion('v2');
    assert.equal([...c.plans.keys()].some((k) => k.includes('/w')), false);
  });
