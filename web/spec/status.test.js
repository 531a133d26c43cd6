import { test } from 'node:test';
import assert from 'node:assert/strict';
import { progressText, STALE_S } from '../src/status.js';

const now = 1000000;
/** @param {Partial<import('../src/status.js').DemoProgress>} p */
const report = (p) => ({ stage: 'basemap', text: 'rendering the basemap', done: 0, total: 0,
  updated: now, ...p });

test('a build step with a count shows its share', () => {
  assert.equal(progressText(report({ done: 16, total: 64 }), now),
    'Building the demo: rendering the basemap 16/64 (25 %)…');
  assert.equal(progressText(report({ stage: 'tiles', text: 'building the tiles' }), now),
    'Building the demo: building the tiles…');
});

test('nothing to say when done, stopped, stale or absent', () => {
  assert.equal(progressText(report({ stage: 'done' }), now), '');
  assert.equal(progressText(report({ stage: 'stopped' }), now), '');
  assert.equal(progressText(report({ updated: now - STALE_S - 1 }), now), '');
  assert.equal(progressText(null, now), '');
  assert.equal(progressText(undefined, now), '');
});
