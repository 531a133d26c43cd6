// retainedTransform: when a layer's last picture may be moved instead of drawn again, and how.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { retainedTransform, Retained } from '../src/retained.js';

const M = 256;
const drawn = { rev: 3, cx: 100, cy: 50, res: 0.5, rot: 0, w: 800, h: 600, pr: 1, m: M };
const frame = (over = {}) => ({ rev: 3, cx: 100, cy: 50, res: 0.5, rot: 0, w: 800, h: 600,
  pr: 1, moving: true, ...over });

/** Where world point (x, y) lands in view pixels when drawn for `d` and moved by `t`. */
function shown(d, t, x, y) {
  // canvas pixel of the point in the picture drawn for d (its box at (-m, -m))
  const qx = (x - d.cx) / d.res + d.w / 2 + d.m;
  const qy = (d.cy - y) / d.res + d.h / 2 + d.m;
  return [-d.m + t.tx + t.s * qx, -d.m + t.ty + t.s * qy];
}
/** Where it belongs in frame f. */
function belongs(f, x, y) {
  return [(x - f.cx) / f.res + f.w / 2, (f.cy - y) / f.res + f.h / 2];
}

test('an unchanged frame reuses the picture as it is', () => {
  assert.deepEqual(retainedTransform(drawn, frame({ moving: false })), { s: 1, tx: 0, ty: 0 });
});

test('a pan moves the picture by the view offset, in whole device pixels', () => {
  const f = frame({ cx: 100 + 10 * 0.5, cy: 50 - 4 * 0.5 });
  const t = retainedTransform(drawn, f);
  assert.deepEqual(t, { s: 1, tx: -10, ty: -4 });
  for (const [x, y] of [[100, 50], [0, 0], [230, -80]]) {
    const [a, b] = shown(drawn, t, x, y);
    const [c, d] = belongs(f, x, y);
    assert.ok(Math.abs(a - c) < 1e-9 && Math.abs(b - d) < 1e-9);
  }
  // while moving a fractional offset is rounded; once still it is drawn again (sharp)
  assert.deepEqual(retainedTransform(drawn, frame({ cx: 100 + 0.3 * 0.5 })), { s: 1, tx: 0, ty: 0 });
  assert.equal(retainedTransform(drawn, frame({ cx: 100 + 0.3 * 0.5, moving: false })), null);
  // on a 2x display the unit is half a CSS pixel
  const d2 = { ...drawn, pr: 2 };
  assert.deepEqual(retainedTransform(d2, frame({ pr: 2, cx: 100 + 0.5 * 0.5 })),
    { s: 1, tx: -0.5, ty: 0 });
});

test('a pan past the margin, or any change of what is drawn, draws again', () => {
  assert.ok(retainedTransform(drawn, frame({ cx: 100 + M * 0.5 })));
  assert.equal(retainedTransform(drawn, frame({ cx: 100 + (M + 1) * 0.5 })), null);
  assert.equal(retainedTransform(drawn, frame({ cy: 50 - (M + 1) * 0.5 })), null);
  for (const over of [{ rev: 4 }, { rot: 0.1 }, { w: 801 }, { h: 601 }, { pr: 2 }]) {
    assert.equal(retainedTransform(drawn, frame(over)), null, JSON.stringify(over));
  }
  assert.equal(retainedTransform(null, frame()), null);
});

test('during a zoom animation the picture is scaled so every point stays in place', () => {
  for (const [res, cx, cy] of [[0.25, 100, 50], [0.4, 120, 40], [0.6, 95, 55]]) {
    const f = frame({ res, cx, cy });
    const t = retainedTransform(drawn, f);
    assert.ok(t, `${res}`);
    assert.ok(Math.abs(t.s - 0.5 / res) < 1e-12);
    for (const [x, y] of [[100, 50], [0, 0], [230, -80]]) {
      const [a, b] = shown(drawn, t, x, y);
      const [c, d] = belongs(f, x, y);
      assert.ok(Math.abs(a - c) < 1e-9 && Math.abs(b - d) < 1e-9, `${res} ${x} ${y}`);
    }
  }
  // zoomed out until the picture no longer covers the view: drawn again
  assert.equal(retainedTransform(drawn, frame({ res: 0.5 * 2 })), null);
  assert.ok(retainedTransform(drawn, frame({ res: 0.5 * 2, partial: true })));
  // a zoom that ended is drawn again, sharp
  assert.equal(retainedTransform(drawn, frame({ res: 0.25, moving: false })), null);
});

test('a picture whose margin was left empty is not panned, but still zooms in place', () => {
  const d = { ...drawn, m: 0, box: M };
  assert.deepEqual(retainedTransform(d, frame({ moving: false })), { s: 1, tx: 0, ty: 0 });
  assert.equal(retainedTransform(d, frame({ cx: 100 + 0.5 })), null);
  const f = frame({ res: 0.25, cx: 101, cy: 49 });
  const t = retainedTransform(d, f);
  assert.ok(t);
  for (const [x, y] of [[100, 50], [0, 0], [230, -80]]) {
    // canvas pixel of the point: its box starts `box` pixels off the view
    const qx = (x - d.cx) / d.res + d.w / 2 + M;
    const qy = (d.cy - y) / d.res + d.h / 2 + M;
    const [c, e] = belongs(f, x, y);
    assert.ok(Math.abs(-M + t.tx + t.s * qx - c) < 1e-9 && Math.abs(-M + t.ty + t.s * qy - e) < 1e-9);
  }
  // zoomed out, the drawn view part no longer covers the view
  assert.equal(retainedTransform(d, frame({ res: 0.6 })), null);
  assert.ok(retainedTransform(d, frame({ res: 0.6, partial: true })));
});

test('Retained draws with a margin and reuses by a CSS transform', () => {
  const ctx = { setTransform() {}, clearRect() {} };
  const canvas = { width: 0, height: 0, style: /** @type {any} */ ({}), getContext: () => ctx };
  const r = new Retained(/** @type {any} */ (canvas), { margin: 10 });
  const fs = { viewState: { center: [0, 0], resolution: 1, rotation: 0 }, size: [100, 50],
    pixelRatio: 2, extent: [-50, -25, 50, 25], coordinateToPixelTransform: [1, 0, 0, -1, 50, 25],
    viewHints: [0, 1] };
  assert.equal(r.reuse(fs, 0), false);
  const g = r.begin(fs, 0);
  assert.deepEqual([g.w, g.h, canvas.width, canvas.height], [240, 140, 240, 140]);
  assert.deepEqual(g.fs.extent, [-60, -35, 60, 35]);
  assert.deepEqual(g.fs.size, [120, 70]);
  assert.deepEqual(g.fs.coordinateToPixelTransform, [1, 0, 0, -1, 60, 35]);
  assert.equal(canvas.style.left, '-10px');
  const moved = { ...fs, viewState: { ...fs.viewState, center: [3, 0] } };
  assert.equal(r.reuse(moved, 0), true);
  assert.equal(canvas.style.transform, 'translate(-3px, 0px)');
  // view pixel (0, 0) is canvas CSS pixel (10 + 3, 10), device (26, 20)
  assert.deepEqual(r.pixel([0, 0]), [26, 20]);
  assert.equal(r.reuse(moved, 1), false);
  assert.deepEqual([r.reused, r.redrawn], [1, 1]);
});
