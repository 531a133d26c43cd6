import { test } from 'node:test';
import assert from 'node:assert/strict';
import {
  percentFromResolution, resolutionFromPercent, parsePercent, clampPercent,
} from '../src/zoom.js';

test('100 % is the full resolution', () => {
  assert.equal(percentFromResolution(0.25, 0.25), 100);
  assert.equal(resolutionFromPercent(100, 0.25), 0.25);
});

test('zooming out doubles the resolution and halves the percentage', () => {
  assert.equal(percentFromResolution(0.5, 0.25), 50);
  assert.equal(resolutionFromPercent(5, 0.25), 5);
  assert.equal(resolutionFromPercent(400, 0.25), 0.0625);
});

test('percent and resolution are inverse', () => {
  for (const p of [0.1, 1, 5, 33.3, 100, 250, 6400]) {
    assert.ok(Math.abs(percentFromResolution(resolutionFromPercent(p, 0.3), 0.3) - p) < 1e-9);
  }
});

const cases = [
  ['150', 150], ['150%', 150], [' 12.5 % ', 12.5], ['0,5', 0.5], ['.5', 0.5], ['1e2', 100],
  ['', null], ['abc', null], ['-5', null], ['0', null], ['5 5', null], ['%', null],
];
for (const [text, want] of cases) {
  test(`parsePercent(${JSON.stringify(text)}) = ${want}`, () => {
    assert.equal(parsePercent(/** @type {string} */ (text)), want);
  });
}

test('clampPercent', () => {
  assert.equal(clampPercent(1e6, 1, 6400), 6400);
  assert.equal(clampPercent(0.01, 1, 6400), 1);
  assert.equal(clampPercent(50, 1, 6400), 50);
});
