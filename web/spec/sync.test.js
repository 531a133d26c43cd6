import { test } from 'node:test';
import assert from 'node:assert/strict';
import { applyCorrection, Sync } from '../src/sync.js';
import { stretch } from '../src/fabric.js';

/** @returns {import('../src/traverse.js').TraverseData} */
function data() {
  const reported = new Float64Array([0, 0, 5, 0, 10, 0, 15, 0, 20, 0]);
  return {
    version: 7, n: 5, reported, corrected: stretch(reported, [2], [10, 2]),
    sol: [1, 1, 2, 2, 3], site: [1, 1, 1, 1, 1], drive: [0, 1, 2, 3, 4], pairs: [3, 3, 3, 3, 3],
    anchors: new Map([[2, [10, 2]]]), diamonds: Int32Array.from([0, 1, 2, 3, 4]),
    reference: null, referenceN: 0, rotations: new Map([[2, 5], [4, 9]]),
  };
}

/**
 * @param {Partial<import('../src/api/types.js').CorrectionEvent>} e
 * @returns {import('../src/api/types.js').CorrectionEvent}
 */
function ev(e) {
  return { id: 8, ts: '', user: 'ann', kind: 'move', point: 4, from: null, to: [21, 3],
    target: null, heading_deg: null, ...e };
}

test('a move that follows the shown version is applied with the fabric stretch', () => {
  const d = data();
  const next = applyCorrection(d, { version: 8, prev: 7, event: ev({}) });
  assert.ok(next);
  assert.equal(next.version, 8);
  assert.deepEqual([...next.anchors.keys()], [2, 4]);
  assert.deepEqual([...next.corrected], [...stretch(d.reported, [2, 4], [10, 2, 21, 3])]);
  assert.deepEqual([...next.rotations.keys()], [2]); // 4's anchor now has no heading
  assert.deepEqual([...d.anchors.keys()], [2]); // the shown data is left as it was
  assert.equal(d.version, 7);
});

test('a reset removes the anchor; anchors stay sorted', () => {
  const d = data();
  const moved = /** @type {import('../src/traverse.js').TraverseData} */ (
    applyCorrection(d, { version: 8, prev: 7, event: ev({ point: 1, to: [5, 1] }) }));
  assert.deepEqual([...moved.anchors.keys()], [1, 2]);
  const reset = applyCorrection(moved, { version: 9, prev: 8,
    event: ev({ id: 9, kind: 'reset', point: 2, to: null }) });
  assert.ok(reset);
  assert.deepEqual([...reset.anchors.keys()], [1]);
  assert.deepEqual([...reset.corrected], [...stretch(d.reported, [1], [5, 1])]);
});

test('anything else is left to a reload', () => {
  const d = data();
  assert.equal(applyCorrection(d, { version: 9, prev: 8, event: ev({}) }), null); // a gap
  assert.equal(applyCorrection(d, { version: 8, event: ev({}) }), null); // no prev
  for (const e of [{ kind: /** @type {const} */ ('undo'), point: null, to: null },
    { kind: /** @type {const} */ ('restore'), point: null, to: null, target: 3 },
    { heading_deg: 90 }, { point: 5 }, { point: -1 }]) {
    assert.equal(applyCorrection(d, { version: 8, prev: 7, event: ev(e) }), null);
  }
  assert.equal(applyCorrection(d, { version: 8, prev: 7 }), null); // a counters event
});

test('Sync applies what it can and reloads for the rest, never both', () => {
  /** @type {import('../src/traverse.js').TraverseData | null} */
  let shown = data();
  /** @typedef {import('../src/traverse.js').TraverseView} View */
  const view = /** @type {View} */ (/** @type {unknown} */ ({
    get data() { return shown; },
    setData(/** @type {import('../src/traverse.js').TraverseData} */ x) { shown = x; },
  }));
  let reloaded = 0;
  let refreshed = 0;
  const sync = new Sync({ view,
    messages: /** @type {import('../src/status.js').Messages} */ (/** @type {unknown} */ ({})),
    loading: /** @type {import('../src/loading.js').LoadingIndicator} */ (
      /** @type {unknown} */ ({})),
    onReload: () => { refreshed++; } });
  sync.version = 7;
  sync.reload = async () => { reloaded++; };
  sync.onEvent({ version: 8, prev: 7, event: ev({}) });
  assert.equal(sync.version, 8);
  assert.equal(shown?.version, 8);
  assert.deepEqual([sync.applied, reloaded, refreshed], [1, 0, 1]);
  sync.onEvent({ version: 8, prev: 7, event: ev({}) }); // already shown: nothing
  assert.deepEqual([sync.applied, reloaded], [1, 0]);
  sync.onEvent({ version: 10, prev: 9, event: ev({ id: 10 }) }); // missed 9: reload
  assert.deepEqual([sync.applied, reloaded], [1, 1]);
  assert.equal(sync.version, 8);
  sync.hold = true; // dragging: never change the path under the pointer
  sync.onEvent({ version: 9, prev: 8, event: ev({ id: 9 }) });
  assert.deepEqual([sync.applied, reloaded], [1, 2]);
});
