import { test } from 'node:test';
import assert from 'node:assert/strict';
import {
  formatSite, formatLonLat, formatDistance, formatBearing, formatPercent, normLon, formatBoth,
} from '../src/format.js';

test('site metres to the centimetre', () => {
  assert.equal(formatSite(12.345, -5.6), 'x 12.35 m, y -5.60 m');
});

test('lon/lat with 7 decimals, longitude east in [0, 360)', () => {
  assert.equal(formatLonLat(-5.5266, -1.9462), 'lat -1.9462000°, lon 354.4734000° E');
  assert.equal(formatLonLat(354.4734, 10), 'lat 10.0000000°, lon 354.4734000° E');
  assert.equal(normLon(360), 0);
  assert.equal(normLon(-0.5), 359.5);
});

test('both ways', () => {
  assert.equal(formatBoth(1, 2, [3, 4]), 'x 1.00 m, y 2.00 m | lat 4.0000000°, lon 3.0000000° E');
});

test('distances', () => {
  assert.equal(formatDistance(0.421), '0.42 m');
  assert.equal(formatDistance(999.994), '999.99 m');
  assert.equal(formatDistance(1234.5), '1.234 km');
});

test('bearings', () => {
  assert.equal(formatBearing(45), '045.0°');
  assert.equal(formatBearing(0), '000.0°');
  assert.equal(formatBearing(359.94), '359.9°');
});

test('zoom percentages', () => {
  assert.equal(formatPercent(100), '100 %');
  assert.equal(formatPercent(1600.2), '1600 %');
  assert.equal(formatPercent(12.5), '12.5 %');
  assert.equal(formatPercent(72.7272), '72.7 %');
  assert.equal(formatPercent(0.45678), '0.457 %');
  assert.equal(formatPercent(5), '5 %');
});
