import { test } from 'node:test';
import assert from 'node:assert/strict';
import { shortcut, nudgeOffset, NudgeBuffer, NUDGE_STEP, NUDGE_STEP_SHIFT } from '../src/history.js';

test('undo and redo shortcuts', () => {
  assert.equal(shortcut({ key: 'z', ctrlKey: true }), 'undo');
  assert.equal(shortcut({ key: 'Z', ctrlKey: true, shiftKey: true }), 'redo');
  assert.equal(shortcut({ key: 'z', metaKey: true }), 'undo');
  assert.equal(shortcut({ key: 'y', ctrlKey: true }), 'redo');
  assert.equal(shortcut({ key: 'z' }), null);
  assert.equal(shortcut({ key: 'z', ctrlKey: true, altKey: true }), null);
});

test('arrow keys nudge by 1 cm, with Shift by 10 cm', () => {
  assert.deepEqual(nudgeOffset({ key: 'ArrowRight' }), [NUDGE_STEP, 0]);
  assert.deepEqual(nudgeOffset({ key: 'ArrowUp', shiftKey: true }), [0, NUDGE_STEP_SHIFT]);
  assert.deepEqual(nudgeOffset({ key: 'ArrowLeft' }), [-0.01, 0]);
  assert.deepEqual(nudgeOffset({ key: 'ArrowDown' }), [0, -0.01]);
  assert.equal(nudgeOffset({ key: 'a' }), null);
  assert.equal(nudgeOffset({ key: 'ArrowUp', ctrlKey: true }), null);
});

/** A fake clock: setTimeout/clearTimeout that run when told. */
function fakeTimers() {
  let t = 0;
  /** @type {Map<number, {at: number, fn: () => void}>} */
  const jobs = new Map();
  let id = 0;
  return {
    setTimeout: (/** @type {() => void} */ fn, /** @type {number} */ ms) => {
      jobs.set(++id, { at: t + ms, fn });
      return id;
    },
    clearTimeout: (/** @type {number} */ i) => jobs.delete(i),
    advance(/** @type {number} */ ms) {
      t += ms;
      for (const [i, j] of [...jobs]) {
        if (j.at <= t) {
          jobs.delete(i);
          j.fn();
        }
      }
    },
  };
}

test('a burst of nudges is one correction after 300 ms of quiet', () => {
  const clock = fakeTimers();
  /** @type {any[]} */
  const sent = [];
  const buf = new NudgeBuffer((p, x, y) => sent.push([p, x, y]), /** @type {any} */ (clock));
  buf.nudge(7, [1, 2], [0.01, 0]);
  clock.advance(200);
  buf.nudge(7, [99, 99], [0.01, 0]); // `from` is ignored mid-burst
  clock.advance(200);
  assert.equal(sent.length, 0);
  assert.deepEqual(buf.nudge(7, [0, 0], [0, -0.1]), [1.02, 1.9]);
  assert.ok(buf.pending);
  clock.advance(300);
  assert.deepEqual(sent, [[7, 1.02, 1.9]]);
  assert.ok(!buf.pending);
});

test('a hundred 1 cm nudges add up to exactly 1 m', () => {
  const clock = fakeTimers();
  /** @type {any[]} */
  const sent = [];
  const buf = new NudgeBuffer((p, x, y) => sent.push([p, x, y]), /** @type {any} */ (clock));
  for (let i = 0; i < 100; i++) {
    buf.nudge(1, [0.3, 0], [0.01, 0]);
  }
  buf.flush();
  assert.deepEqual(sent, [[1, 1.3, 0]]);
});

test('nudging another point sends the pending one first; cancel drops it', () => {
  const clock = fakeTimers();
  /** @type {any[]} */
  const sent = [];
  const buf = new NudgeBuffer((p, x, y) => sent.push([p, x, y]), /** @type {any} */ (clock));
  buf.nudge(1, [0, 0], [0.01, 0]);
  buf.nudge(2, [5, 5], [0, 0.01]);
  assert.deepEqual(sent, [[1, 0.01, 0]]);
  buf.cancel();
  clock.advance(1000);
  assert.equal(sent.length, 1);
});
