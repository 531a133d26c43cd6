// The lat/lon graticule's steps, values and labels (issue 10 item 6).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { niceStep, gridValues, gridLabel } from '../src/graticule.js';

test('niceStep: 1, 2, 5 x 10^k with at most six lines', () => {
  assert.equal(niceStep(1), 0.2);
  assert.equal(niceStep(0.05), 0.01);
  assert.equal(niceStep(0.0012), 0.0002);
  assert.equal(niceStep(30), 5);
  assert.equal(niceStep(0), 1);
});

test('gridValues: the multiples of the step in range', () => {
  assert.deepEqual(gridValues(175.46, 175.49, 0.01), [175.46, 175.47, 175.48, 175.49]);
  assert.deepEqual(gridValues(-14.575, -14.561, 0.005), [-14.575, -14.57, -14.565]);
});

test('gridLabel: east longitude 0..360 and N/S latitude, decimals from the step', () => {
  assert.equal(gridLabel(175.47, 0.01, 'lon'), '175.47°E');
  assert.equal(gridLabel(-10, 5, 'lon'), '350°E');
  assert.equal(gridLabel(-14.57, 0.01, 'lat'), '14.57°S');
  assert.equal(gridLabel(18.4, 0.2, 'lat'), '18.4°N');
});
