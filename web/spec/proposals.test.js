import { test } from 'node:test';
import assert from 'node:assert/strict';
import { ghostOf, arrowAngle, headRotation } from '../src/proposals.js';

test('the ghost is the mosaic pyramid\'s level-0 tile from the extent\'s top-left', () => {
  const g = ghostOf({
    tile_url: '/tiles/mosaic-7/b1/{z}/{x}/{y}.webp',
    info: { extent: [-15, -15, 15, 15], resolution: 0.01, max_zoom: 4, tile_size: 256 },
  });
  assert.equal(g.path, '/tiles/mosaic-7/b1/0/0/0.webp');
  assert.equal(g.left, -15);
  assert.equal(g.top, 15);
  assert.ok(Math.abs(g.size - 40.96) < 1e-9); // 256 px at 16 cm
});

test('arrow angles follow the canvas (y down): north is up', () => {
  assert.ok(Math.abs(arrowAngle([0, 0], [1, 0])) < 1e-12);
  assert.ok(Math.abs(arrowAngle([0, 0], [0, 1]) + Math.PI / 2) < 1e-12);
});

test('the arrow head points from the current to the proposed position', () => {
  const near = (/** @type {number} */ a, /** @type {number} */ b) => Math.abs(a - b) < 1e-12;
  assert.ok(near(headRotation([0, 0], [0, 5]), 0)); // north: apex up
  assert.ok(near(headRotation([0, 0], [5, 0]), Math.PI / 2)); // east: right
  assert.ok(near(headRotation([0, 0], [0, -5]), Math.PI)); // south: down
});

test('the controller follows proposals_version (and, with open proposals, the corrections)',
  async () => {
  const { ProposalsController } = await import('../src/proposals.js');
  /** @type {string[]} */
  const streamed = [];
  const editor = {
    edit: async () => true,
    /** @param {import('../src/proposals.js').StreamVersions} v */
    onStream: (v) => { streamed.push(`sync ${v.version}`); },
  };
  const map = /** @type {import('ol/Map.js').default} */ (/** @type {unknown} */ (
    { addLayer: () => {} }));
  const pc = new ProposalsController(map, editor, () => {}, () => {});
  let loads = 0;
  pc.load = async () => { loads++; };
  pc.version = 3;
  editor.onStream({ version: 1, proposals_version: 3 }); // the version shown: nothing
  assert.equal(loads, 0);
  assert.deepEqual(streamed, ['sync 1']); // the page's own hook still runs
  editor.onStream({ version: 2, proposals_version: 3 }); // a correction, no proposals shown
  assert.equal(loads, 0);
  editor.onStream({ version: 2, proposals_version: 4 }); // someone suggested or accepted
  assert.equal(loads, 1);
  pc.version = 4;
  pc.byPoint.set(7, {
    point: 7, x: 1, y: 2, heading_deg: null, rotation_deg: null, confidence: 0.9,
    confident: true, status: 'open', created: '', from: [0, 0],
  });
  editor.onStream({ version: 3, proposals_version: 4 }); // arrows start elsewhere now
  assert.equal(loads, 2);
});
