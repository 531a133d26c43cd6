// pathtrace.js: the traverse's drawing rules (visible segments, thinned to a tolerance; diamonds).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { tracePath } from '../src/pathtrace.js';

/** A sink that records runs of vertices. */
function recorder() {
  /** @type {number[][][]} */
  const runs = [];
  return {
    runs,
    moveTo(x, y) { runs.push([[x, y]]); },
    lineTo(x, y) { runs[runs.length - 1].push([x, y]); },
  };
}

/** Distance from p to segment ab. */
function segDist(p, a, b) {
  const dx = b[0] - a[0];
  const dy = b[1] - a[1];
  const l2 = dx * dx + dy * dy;
  const t = l2 > 0 ? Math.max(0, Math.min(1, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2)) : 0;
  return Math.hypot(p[0] - a[0] - t * dx, p[1] - a[1] - t * dy);
}

/** Largest distance from the points of `pts` to the polyline `run`. */
function deviation(pts, run) {
  let worst = 0;
  for (const p of pts) {
    let best = Infinity;
    for (let i = 1; i < run.length; i++) {
      best = Math.min(best, segDist(p, run[i - 1], run[i]));
    }
    worst = Math.max(worst, best);
  }
  return worst;
}

/** A seeded random walk with smooth turns, reversals and stops (a rover path), flat. */
function walk(n, seed, stops = true) {
  let s = seed >>> 0;
  const rnd = () => ((s = (s * 1664525 + 1013904223) >>> 0) / 2 ** 32);
  const flat = new Float64Array(2 * n);
  let x = 5e5;
  let y = 5e5;
  let h = 0;
  for (let i = 0; i < n; i++) {
    flat[2 * i] = x;
    flat[2 * i + 1] = y;
    h += (rnd() - 0.5) * 0.6 + (rnd() < 0.02 ? Math.PI : 0);
    const step = stops && rnd() < 0.05 ? 0 : 0.1 + rnd() * 3;
    x += step * Math.cos(h);
    y += step * Math.sin(h);
  }
  return flat;
}

const ID = [1, 0, 0, 1, 0, 0];

test('every point of a visible path lies within the tolerance of what is drawn', () => {
  for (const seed of [1, 2, 3, 4, 5, 6, 7, 8]) {
    const flat = walk(3000, seed);
    const sink = recorder();
    const tol = 0.5;
    const k = tracePath(sink, flat, 3000, ID, 1, 1e6, 1e6, 4, tol);
    assert.equal(sink.runs.length, 1);
    const run = sink.runs[0];
    assert.equal(k, run.length);
    assert.ok(k < 3000, `thinned: ${k} of 3000`);
    assert.deepEqual(run[0], [flat[0], flat[1]]);
    assert.deepEqual(run[run.length - 1], [flat[5998], flat[5999]]);
    const pts = [];
    for (let i = 0; i < 3000; i++) pts.push([flat[2 * i], flat[2 * i + 1]]);
    const dev = deviation(pts, run);
    assert.ok(dev <= tol * 1.001, `seed ${seed}: deviation ${dev}`);
  }
});

test('tolerance 0 keeps every vertex of a path without stops', () => {
  const flat = walk(500, 9, false);
  const sink = recorder();
  assert.equal(tracePath(sink, flat, 500, ID, 1, 1e6, 1e6, 0, 0), 500);
});

test('an out-and-back drive is drawn to its far end', () => {
  const flat = new Float64Array([0, 0, 10, 0, 20, 0, 30, 0, 20, 0, 10, 0, 0, 0]);
  const sink = recorder();
  tracePath(sink, flat, 7, ID, 1, 100, 100, 5, 0.5);
  const xs = sink.runs[0].map((p) => p[0]);
  assert.equal(Math.max(...xs), 30);
  assert.deepEqual(sink.runs[0][sink.runs[0].length - 1], [0, 0]);
});

test('segments off the canvas are not drawn; runs restart where the path comes back', () => {
  // y = 10 from x = 0 to 100, then far off to the right, then back
  const pts = [[0, 10], [50, 10], [100, 10], [500, 10], [900, 10], [500, 20], [50, 20], [0, 20]];
  const flat = Float64Array.from(pts.flat());
  const sink = recorder();
  tracePath(sink, flat, pts.length, ID, 1, 200, 100, 4, 0);
  assert.equal(sink.runs.length, 2);
  for (const run of sink.runs) {
    for (const [x] of run) {
      assert.ok(x <= 500, `vertex at x = ${x} beyond the segment entering the margin`);
    }
  }
  assert.deepEqual(sink.runs[0][0], [0, 10]);
  assert.deepEqual(sink.runs[1][sink.runs[1].length - 1], [0, 20]);
});

test('the transform and the pixel ratio map map units to device pixels', () => {
  // OpenLayers' coordinateToPixelTransform at resolution 0.25 m/px, view centre (100, 50)
  // on a 400 x 200 px map: px = 4 (x - 100) + 200, py = -4 (y - 50) + 100
  const tf = [4, 0, 0, -4, -200, 300];
  const flat = new Float64Array([100, 50, 110, 50]);
  const sink = recorder();
  tracePath(sink, flat, 2, tf, 2, 800, 400, 0, 0);
  assert.deepEqual(sink.runs, [[[400, 200], [480, 200]]]);
});

test('diamonds are drawn at the listed points in view only, as one path', async () => {
  const { drawDiamonds, DIAMOND } = await import('../src/pathtrace.js');
  const calls = [];
  const ctx = {
    beginPath() { calls.push(['begin']); },
    moveTo(x, y) { calls.push(['M', x, y]); },
    lineTo(x, y) { calls.push(['L', x, y]); },
    closePath() { calls.push(['Z']); },
    fill() { calls.push(['fill', this.fillStyle]); },
    stroke() { calls.push(['stroke', this.strokeStyle]); },
  };
  // points 0 (in view), 1 (far outside), 2 (in view); pixel = map coordinate
  const flat = new Float64Array([10, 10, 5000, 10, 50, 40]);
  const n = drawDiamonds(/** @type {any} */ (ctx), flat, [0, 1, 2], ID, 1, 100, 100, DIAMOND);
  assert.equal(n, 2);
  const r = DIAMOND.radius;
  assert.deepEqual(calls.filter((c) => c[0] === 'M'), [['M', 10, 10 - r], ['M', 50, 40 - r]]);
  assert.deepEqual(calls.slice(-2), [['fill', DIAMOND.fill], ['stroke', DIAMOND.stroke]]);
  assert.equal(drawDiamonds(/** @type {any} */ (ctx), flat, [1], ID, 1, 100, 100, DIAMOND), 0);
});
