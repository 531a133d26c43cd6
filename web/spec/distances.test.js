// Ground distances (haversine against pyproj Geod figures), the scale bar's local scale, the
// diamonds' thinning and the traverse's locations (issue 10 items 1 and 3).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { haversine, geoBearing, groundPerUnit, thinByCell } from '../src/geometry.js';

const R = 3396190;

test('haversine matches pyproj Geod(a=R, b=R) at Gusev, Gale, Jezero and 70 N', () => {
  // reference values: pyproj.Geod(a=3396190, b=3396190).inv(lon1, lat1, lon2, lat2)[2]
  const cases = [
    [175.4729, -14.5692, 175.4829, -14.5792, 824.8944],
    [137.4417, -4.5895, 137.4517, -4.5795, 836.9309],
    [77.4509, 18.4446, 77.4609, 18.4546, 817.0123],
    [10.0, 70.0, 10.1, 70.0, 2027.3138],
  ];
  for (const [lo1, la1, lo2, la2, want] of cases) {
    const got = haversine(lo1, la1, lo2, la2, R);
    assert.ok(Math.abs(got / want - 1) < 1e-6, `${got} vs ${want}`);
  }
  assert.equal(haversine(1, 2, 1, 2, R), 0);
});

test('geoBearing: north is 0, east is 90', () => {
  assert.ok(Math.abs(geoBearing(0, 0, 0, 1)) < 1e-9);
  assert.ok(Math.abs(geoBearing(0, 0, 1, 0) - 90) < 1e-9);
});

test('groundPerUnit: true scale on lat_ts, cos(lat) at 70 N in an equatorial frame', () => {
  assert.deepEqual(groundPerUnit(18.4, 18.4), [1, 1]);
  const [kx, ky] = groundPerUnit(70, 0);
  assert.ok(Math.abs(kx - Math.cos((70 * Math.PI) / 180)) < 1e-12 && ky === 1);
});

test('thinByCell keeps one point per cell, priority first, sorted output', () => {
  // 100 points 1 m apart on a line; cells of 10 m keep one in ten
  const flat = new Float64Array(200);
  for (let i = 0; i < 100; i++) {
    flat[2 * i] = i + 0.5;
  }
  const idx = Int32Array.from({ length: 100 }, (_, i) => i);
  const kept = thinByCell(flat, idx, 10);
  assert.equal(kept.length, 10);
  assert.deepEqual(Array.from(kept.slice(0, 3)), [0, 10, 20]);
  // point 57 claims its cell before 50
  const withSel = thinByCell(flat, idx, 10, [57]);
  assert.ok(withSel.includes(57) && !withSel.includes(50));
  assert.deepEqual(Array.from(withSel), Array.from(withSel).sort((a, b) => a - b));
  // a priority point not among the candidates is not added
  assert.ok(!thinByCell(flat, Int32Array.from([1, 2]), 10, [57]).includes(57));
  // small cells keep everything
  assert.equal(thinByCell(flat, idx, 0.1).length, 100);
});
