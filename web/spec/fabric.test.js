// Unit tests of web/src/fabric.js: `node --test web/spec/` (node 20).
import { test } from "node:test";
import assert from "node:assert/strict";
import { readFileSync } from "node:fs";
import { fileURLToPath } from "node:url";
import { dirname, join } from "node:path";

import { stretch, restretchAround, withStart, CHORD_RATIO } from "../src/fabric.js";

const here = dirname(fileURLToPath(import.meta.url));
const vectors = JSON.parse(
  readFileSync(join(here, "..", "..", "tests", "data", "fabric_vectors.json"), "utf8"),
);

function close(actual, expected, tol, what) {
  assert.equal(actual.length, expected.length, `${what}: length`);
  for (let i = 0; i < expected.length; i++) {
    assert.ok(Number.isFinite(actual[i]), `${what}: value ${i} is not finite`);
    assert.ok(Math.abs(actual[i] - expected[i]) <= tol,
      `${what}: value ${i} is ${actual[i]}, expected ${expected[i]}`);
  }
}

for (const c of vectors.cases) {
  test(`vector: ${c.name}`, () => {
    const reported = Float64Array.from(c.reported);
    const out = stretch(reported, c.anchor_idx, Float64Array.from(c.anchor_xy), undefined,
      c.chord_ratio);
    close(out, c.expected, vectors.tolerance, c.name);
  });
}

test("default chord ratio matches the vectors' generator", () => {
  assert.deepEqual([...CHORD_RATIO], vectors.cases[0].chord_ratio);
});

test("anchors land exactly", () => {
  const reported = Float64Array.from([0, 0, 5, 1, 9, 3, 14, 2, 20, 0]);
  const { idx, xy } = withStart(reported, [2, 4], [10, 5, 21, 2]);
  const out = stretch(reported, idx, xy);
  assert.equal(out[4], 10);
  assert.equal(out[5], 5);
  assert.equal(out[8], 21);
  assert.equal(out[9], 2);
  assert.equal(out[0], 0);
});

test("restretchAround equals a full recompute and touches only two segments", () => {
  const n = 500;
  const reported = new Float64Array(2 * n);
  let x = 0;
  let y = 0;
  for (let i = 0; i < n; i++) {
    x += 1 + Math.sin(i * 0.37);
    y += Math.cos(i * 0.11);
    reported[2 * i] = x;
    reported[2 * i + 1] = y;
  }
  const anchorsIdx = [0, 100, 200, 300, 400];
  const xy = new Float64Array(anchorsIdx.length * 2);
  anchorsIdx.forEach((a, j) => {
    xy[2 * j] = reported[2 * a] + j;
    xy[2 * j + 1] = reported[2 * a + 1] - j;
  });
  const idx = Int32Array.from(anchorsIdx);
  const corrected = stretch(reported, idx, xy);
  const before = Float64Array.from(corrected);
  // drag anchor at point 200 through several positions
  for (const [dx, dy] of [[3, 1], [-2, 5], [7, -4]]) {
    xy[4] = reported[400] + dx;
    xy[5] = reported[401] + dy;
    const [lo, hi] = restretchAround(reported, corrected, idx, xy, 200);
    assert.deepEqual([lo, hi], [100, 300]);
  }
  close(corrected, stretch(reported, idx, xy), 1e-9, "incremental vs full");
  for (let i = 0; i < 2 * 100; i++) assert.equal(corrected[i], before[i]);
  for (let i = 2 * 300; i < 2 * n; i++) assert.equal(corrected[i], before[i]);
  // the last anchor moves the tail rigidly
  xy[8] += 10;
  assert.deepEqual(restretchAround(reported, corrected, idx, xy, 400), [300, n]);
  close(corrected, stretch(reported, idx, xy), 1e-9, "tail");
  assert.throws(() => restretchAround(reported, corrected, idx, xy, 150), RangeError);
});

test("degenerate input never gives NaN", () => {
  const reported = new Float64Array(20).fill(3); // ten coincident points
  const out = stretch(reported, [4, 9], [5, 5, 5, 5]);
  for (const v of out) assert.ok(Number.isFinite(v));
  assert.equal(stretch(new Float64Array(0), [], []).length, 0);
});
