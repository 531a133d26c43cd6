import { test } from 'node:test';
import assert from 'node:assert/strict';

import { directTiles, drawList, mosaicExtent, planTiles } from '../src/mosaics/planner.js';
import { radians, rotatePoint, rotatedBounds, turnAbout } from '../src/mosaics/rotation.js';
import { Painter } from '../src/mosaics/painter.js';
import { DEFAULT_GRID, mosaicTileBounds } from '../src/overlay.js';

/** @typedef {import('../src/mosaics/planner.js').Mosaic} Mosaic */

/**
 * A 30 m square mosaic (600 px at 5 cm, 3 x 3 tiles at z = 2) at `shift`, turned `rotation`.
 * @param {number} point
 * @param {number} rank
 * @param {number[]} shift
 * @param {number} [rotation]
 * @returns {Mosaic}
 */
function mosaic(point, rank, shift, rotation = 0) {
  return {
    entry: {
      point, draw_order: rank, tile_url: `/tiles/m${point}/{z}/{x}/{y}.png`,
      info: { tile_size: 256, resolution: 0.05, max_zoom: 2, width: 600, height: 600,
        extent: [-15, -15, 15, 15] },
    },
    rank, shift, visible: true, opacity: 1, rotation,
  };
}

const VIEW = { extent: [-40, -40, 60, 60], resolution: 0.04 };

/**
 * @param {number[]} a
 * @param {number[]} b
 * @param {number} [eps]
 */
function close(a, b, eps = 1e-9) {
  assert.equal(a.length, b.length);
  a.forEach((v, i) => assert.ok(Math.abs(v - b[i]) < eps, `${a} != ${b}`));
}

/**
 * Points of the mosaic's own (unrotated) extent, placed: a grid over it, edges included.
 * @param {Mosaic} m
 * @param {number} n
 * @returns {number[][]}
 */
function footprintPoints(m, n) {
  const e = m.entry.info.extent;
  const out = [];
  for (let i = 0; i <= n; i++) {
    for (let j = 0; j <= n; j++) {
      out.push([m.shift[0] + e[0] + ((e[2] - e[0]) * i) / n,
        m.shift[1] + e[1] + ((e[3] - e[1]) * j) / n]);
    }
  }
  return out;
}

test('a point turned clockwise: north goes east; turning back undoes it', () => {
  close(rotatePoint([0, 1], [0, 0], 90), [1, 0]);
  close(rotatePoint([11, 5], [10, 5], 90), [10, 4]); // east of the centre goes south
  close(rotatePoint(rotatePoint([3, -7], [1, 2], 4.2), [1, 2], -4.2), [3, -7]);
  assert.equal(radians(180), Math.PI);
});

test('the box of a turned box holds every turned point of it, and no more than needed', () => {
  for (const deg of [0, 3, -5, 30, 90, 137, -170]) {
    const b = [2, -1, 6, 7];
    const c = [3, 1];
    const r = rotatedBounds(b, c, deg);
    const corners = [[b[0], b[1]], [b[2], b[1]], [b[0], b[3]], [b[2], b[3]]]
      .map((p) => rotatePoint(p, c, deg));
    // the turned corners touch every side: the tightest box
    close([Math.min(...corners.map((p) => p[0])), Math.min(...corners.map((p) => p[1])),
      Math.max(...corners.map((p) => p[0])), Math.max(...corners.map((p) => p[1]))], r);
  }
  assert.deepEqual(rotatedBounds([0, 0, 1, 1], [5, 5], 0), [0, 0, 1, 1]);
});

test('a rotated mosaic\'s extent covers its turned footprint', () => {
  for (const deg of [0, 4.5, -5, 45, 200]) {
    const m = mosaic(1, 0, [12.5, -3], deg);
    const e = mosaicExtent(m);
    for (const p of footprintPoints(m, 12)) {
      const q = rotatePoint(p, m.shift, deg);
      assert.ok(q[0] >= e[0] - 1e-9 && q[0] <= e[2] + 1e-9 && q[1] >= e[1] - 1e-9 &&
        q[1] <= e[3] + 1e-9, `${deg}: ${q} outside ${e}`);
    }
  }
  // a 5 degree turn grows the box by 30 (|cos| + |sin| - 1) m: about 1.3 m a side
  const e = mosaicExtent(mosaic(1, 0, [0, 0], 5));
  close(e, [-1, -1, 1, 1].map((s) => s * 15 * (Math.cos(radians(5)) + Math.sin(radians(5)))));
});

test('direct tiles of a rotated mosaic cover every view point its turned footprint covers', () => {
  const view = [-3, 4, 9, 16]; // a part of the mosaic: not every tile is needed
  for (const deg of [5, -5, 40, 90]) {
    const m = mosaic(2, 0, [1, 2], deg);
    const tiles = directTiles(m, view, 0.04);
    assert.ok(tiles.length > 0 && tiles.length < 9, `${deg}: ${tiles.length} tiles`);
    const boxes = tiles.map((t) => mosaicTileBounds(m.entry.info, 1, 2, t.z, t.x, t.y));
    for (const p of footprintPoints(m, 60)) {
      const q = rotatePoint(p, m.shift, deg);
      if (q[0] > view[0] && q[0] < view[2] && q[1] > view[1] && q[1] < view[3]) {
        // q is drawn from the tile holding p (the unrotated point)
        assert.ok(boxes.some((b) => p[0] >= b[0] - 1e-9 && p[0] <= b[2] + 1e-9 &&
          p[1] >= b[1] - 1e-9 && p[1] <= b[3] + 1e-9), `${deg}: no tile for ${p} (${q})`);
      }
    }
  }
  // the whole mosaic in view: all 9 tiles, rotated or not
  assert.equal(directTiles(mosaic(2, 0, [0, 0], 5), VIEW.extent, 0.04).length, 9);
  assert.equal(directTiles(mosaic(2, 0, [0, 0], 0), VIEW.extent, 0.04).length, 9);
});

test('a mosaic turned out of view is not drawn; one turned into view is', () => {
  // the view holds only the corner region just east of the unrotated mosaic's NE corner,
  // which a 45 degree turn reaches (the turned corner is 21.2 m east of the centre)
  const view = { extent: [16, -2, 20, 2], resolution: 0.04 };
  const none = { culling: false, only: -1, dragged: -1, plans: [] };
  assert.equal(drawList([mosaic(1, 0, [0, 0])], view, DEFAULT_GRID, none).length, 0);
  const turned = drawList([mosaic(1, 0, [0, 0], 45)], view, DEFAULT_GRID, none);
  assert.ok(turned.length > 0);
});

test('culling on: rotated mosaics are not planned; drawn directly above the plans', () => {
  const a = mosaic(1, 0, [0, 0]); // planned
  const b = mosaic(2, 2, [20, 0], 4); // rotated, above
  const c = mosaic(3, 1, [0, 20], -3); // rotated, below b
  const tilesA = planTiles([a], VIEW, DEFAULT_GRID);
  assert.deepEqual(planTiles([a, b, c], VIEW, DEFAULT_GRID), tilesA);
  assert.deepEqual(planTiles([b, c], VIEW, DEFAULT_GRID), []);
  // a stale plan naming a rotated mosaic's tile is not drawn from the plan
  const plans = [{ tiles: [{ point: 1, z: 2, x: 0, y: 0, url: '/tiles/m1/2/0/0.png' },
    { point: 2, z: 2, x: 1, y: 1, url: '/tiles/m2/2/1/1.png' }] }];
  const list = drawList([a, b, c], VIEW, DEFAULT_GRID,
    { culling: true, only: -1, dragged: -1, plans });
  assert.deepEqual(list.filter((t) => t.planned).map((t) => t.url), ['/tiles/m1/2/0/0.png']);
  const direct = list.filter((t) => !t.planned);
  assert.equal(direct.length, 18);
  // after the plans, bottom first among themselves (c's rank 1 below b's rank 2)
  assert.ok(list.findIndex((t) => !t.planned) > list.findIndex((t) => t.planned));
  assert.deepEqual([...new Set(direct.map((t) => t.m.entry.point))], [3, 2]);
  // dragged: still last, on top
  const dragged = drawList([a, b, c], VIEW, DEFAULT_GRID,
    { culling: true, only: -1, dragged: 3, plans });
  assert.equal(dragged[dragged.length - 1].m.entry.point, 3);
  assert.equal(dragged.filter((t) => t.m.entry.point === 3).length, 9);
});

test('unrotated mosaics: the same draw list with rotation 0 as without the field', () => {
  const plain = mosaic(1, 0, [3, 4]);
  delete plain.rotation;
  const zero = mosaic(1, 0, [3, 4], 0);
  const off = { culling: false, only: -1, dragged: -1, plans: [] };
  assert.deepEqual(drawList([plain], VIEW, DEFAULT_GRID, off).map((t) => t.url),
    drawList([zero], VIEW, DEFAULT_GRID, off).map((t) => t.url));
  assert.deepEqual(mosaicExtent(plain), [-12, -11, 18, 19]);
});

/** A canvas context that records its transform calls and draws. */
class Recorder {
  constructor() {
    /** @type {string[]} */
    this.calls = [];
    this.globalAlpha = 1;
    this.imageSmoothingEnabled = true;
  }

  save() { this.calls.push('save'); }

  restore() { this.calls.push('restore'); }

  /** @param {number} x @param {number} y */
  translate(x, y) { this.calls.push(`translate ${x.toFixed(3)} ${y.toFixed(3)}`); }

  /** @param {number} a */
  rotate(a) { this.calls.push(`rotate ${a.toFixed(6)}`); }

  /** @param {...unknown} a */
  drawImage(...a) { this.calls.push(`drawImage ${a.slice(1).join(' ')}`); }
}

test('the painter turns a rotated mosaic\'s tiles about the location\'s pixel', () => {
  const img = /** @type {ImageBitmap} */ (/** @type {unknown} */ ({ width: 256, height: 256 }));
  const images = /** @type {import('../src/mosaics/images.js').ImageCache} */ (
    /** @type {unknown} */ ({ get: () => ({ state: 'loaded', img }), peek: () => null }));
  const grid = { origin: [0, 100], res0: 327.68, tile_size: 256 };
  const painter = new Painter(images, () => grid);
  const fs = { extent: [0, 0, 100, 100], resolution: 0.1, pixelRatio: 1 };
  const m = mosaic(1, 0, [50, 50], 5);
  const t = { m, z: 2, x: 0, y: 0, url: '/tiles/m1/2/0/0.png' };
  const ctx = new Recorder();
  const c2d = /** @type {CanvasRenderingContext2D} */ (/** @type {unknown} */ (ctx));
  assert.equal(painter.drawEntry(c2d, fs, t, [0, 0], null), true);
  // the location (50, 50) is pixel (500, 500); tile 0/0 spans [35, 47.8] x [52.2, 65] m, so
  // relative to the location it starts at (-150, -150) px and is 128 px wide
  assert.deepEqual(ctx.calls, ['save', 'translate 500.000 500.000',
    `rotate ${radians(5).toFixed(6)}`, 'drawImage -150 -150 129 129', 'restore']);
  // unrotated: no transform at all
  const flat = new Recorder();
  painter.drawEntry(/** @type {CanvasRenderingContext2D} */ (/** @type {unknown} */ (flat)), fs,
    { ...t, m: mosaic(1, 0, [50, 50]) }, [0, 0], null);
  assert.deepEqual(flat.calls, ['drawImage 350 350 128 128']);
  // the helper alone
  const h = new Recorder();
  turnAbout(/** @type {CanvasRenderingContext2D} */ (/** @type {unknown} */ (h)), 1, 2, 0);
  assert.deepEqual(h.calls, ['translate 1.000 2.000']);
});
