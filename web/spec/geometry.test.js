import { test } from 'node:test';
import assert from 'node:assert/strict';
import { distance, bearing, nearest } from '../src/geometry.js';

test('distance is Euclidean in metres', () => {
  assert.equal(distance([0, 0], [3, 4]), 5);
});

const bearings = [
  [[0, 1], 0], [[1, 1], 45], [[1, 0], 90], [[1, -1], 135], [[0, -1], 180], [[-1, 0], 270],
  [[-1, 1], 315],
];
for (const [to, want] of bearings) {
  test(`bearing to ${to} is ${want}° clockwise from north`, () => {
    assert.ok(Math.abs(bearing([0, 0], /** @type {number[]} */ (to)) - /** @type {number} */ (want)) < 1e-12);
  });
}

test('bearing is in [0, 360)', () => {
  const b = bearing([0, 0], [-1e-18, 1]);
  assert.ok(b >= 0 && b < 360);
});

test('nearest within tolerance among listed indices', () => {
  const flat = [0, 0, 10, 0, 20, 0, 30, 0];
  assert.equal(nearest(flat, [1, 3], 11, 1, 3), 0);
  assert.equal(nearest(flat, [1, 3], 29, 0, 3), 1);
  assert.equal(nearest(flat, [1, 3], 20, 0, 3), -1); // index 2 is not listed
  assert.equal(nearest(flat, [], 0, 0, 100), -1);
});
