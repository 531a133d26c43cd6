import { test } from 'node:test';
import assert from 'node:assert/strict';
import { anchorsFor } from '../src/anchors.js';

const corrected = Float64Array.from([0, 0, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0]);

test('the start is an implicit anchor and the moved point is added', () => {
  const a = anchorsFor(new Map([[4, [4, 1]]]), corrected, 2);
  assert.deepEqual([...a.anchorIdx], [0, 2, 4]);
  assert.deepEqual([...a.anchorXY], [0, 0, 2, 0, 4, 1]);
  assert.equal(a.moved, 1);
});

test('moving a corrected location keeps its anchor once', () => {
  const a = anchorsFor(new Map([[4, [4, 1]], [1, [1, 2]]]), corrected, 4);
  assert.deepEqual([...a.anchorIdx], [0, 1, 4]);
  assert.equal(a.moved, 2);
  assert.deepEqual([...a.anchorXY.slice(4)], [4, 1]);
});

test('moving the start', () => {
  const a = anchorsFor(new Map(), corrected, 0);
  assert.deepEqual([...a.anchorIdx], [0]);
  assert.equal(a.moved, 0);
});
