import { test } from 'node:test';
import assert from 'node:assert/strict';
import { makeFrame, siteToLonLat, lonLatToSite } from '../src/coords.js';

// Values from rovermap.body.SiteFrame.from_reference(lat=-1.9462, lon=354.4734):
// origin = E/N of the reference point; eqc centred on it.
const R = 3396190;
const lat0 = -1.9462;
const lon0 = 354.4734;
const frame = makeFrame({
  origin: [0, (R * lat0 * Math.PI) / 180],
  eqc: { radius_m: R, lat_ts: lat0, lon_c: lon0, false_easting: 0, false_northing: 0 },
});

test('the site origin is the reference point', () => {
  const [lon, lat] = siteToLonLat(frame, 0, 0);
  assert.ok(Math.abs(lon - lon0) < 1e-12);
  assert.ok(Math.abs(lat - lat0) < 1e-12);
});

test('1 km east is 1000 / (R cos lat_ts) radians of longitude', () => {
  const [lon] = siteToLonLat(frame, 1000, 0);
  const expected = lon0 + ((1000 / (R * Math.cos((lat0 * Math.PI) / 180))) * 180) / Math.PI;
  assert.ok(Math.abs(lon - expected) < 1e-12);
});

test('north is latitude', () => {
  const [, lat] = siteToLonLat(frame, 0, 1000);
  assert.ok(Math.abs(lat - (lat0 + (1000 / R) * (180 / Math.PI))) < 1e-12);
});

test('round trip to better than 0.1 mm', () => {
  for (const [x, y] of [[0, 0], [123.45, -67.89], [-5000, 20000], [0.01, 0.01]]) {
    const [lon, lat] = siteToLonLat(frame, x, y);
    const [x2, y2] = lonLatToSite(frame, lon, lat);
    assert.ok(Math.abs(x2 - x) < 1e-4 && Math.abs(y2 - y) < 1e-4, `${x},${y} -> ${x2},${y2}`);
  }
});

test('false easting/northing are honoured', () => {
  const f = makeFrame({ origin: [1000, 2000],
    eqc: { radius_m: R, lat_ts: 0, lon_c: 0, false_easting: 1000, false_northing: 2000 } });
  const [lon, lat] = siteToLonLat(f, 0, 0);
  assert.ok(Math.abs(lon) < 1e-12 && Math.abs(lat) < 1e-12);
});

test('a non-equirectangular site is refused with a clear error', () => {
  assert.throws(() => makeFrame({ origin: [0, 0], eqc: null }), /not equirectangular/);
});
