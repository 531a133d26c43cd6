import { test } from 'node:test';
import assert from 'node:assert/strict';

import { diffLayers, isEmpty, LayerSync } from '../src/layersync.js';
import { entryTemplate } from '../src/tilegrid.js';

/** @typedef {import('../src/api/types.js').LayerEntry} LayerEntry */

/**
 * A `/api/layers` entry of build `build` (tile_url as the server makes it).
 * @param {string} id
 * @param {string} build
 * @param {Partial<LayerEntry>} [o]
 * @returns {LayerEntry}
 */
function entry(id, build, o = {}) {
  const info = { build, ext: 'png', tile_size: 256, width: 600, height: 400, max_zoom: 2,
    resolution: 0.5, extent: [0, 0, 300, 200] };
  const e = { id, name: id, kind: 'image', position: 0, visible: true, opacity: 1, info,
    tile_url: '', ...o };
  return { ...e, tile_url: entryTemplate(e) };
}

test('an unchanged list has an empty diff', () => {
  const a = [entry('base', 'bs1aaaaaa'), entry('dem', 'bs1bbbbbb', { kind: 'dem', position: 1 })];
  const b = a.map((e) => ({ ...e, info: { ...e.info } }));
  const d = diffLayers(a, b);
  assert.ok(isEmpty(d));
  assert.deepEqual(d.unchanged, ['base', 'dem']);
});

test('a new build is a rebuild; added, removed and restyled layers are told apart', () => {
  const old = [entry('base', 'bs1aaaaaa'), entry('gone', 'bs1cccccc', { position: 1 }),
    entry('dim', 'bs1dddddd', { position: 2 })];
  const next = [entry('base', 'bs1eeeeee'), entry('dim', 'bs1dddddd', { position: 1, opacity: 0.5 }),
    entry('new', 'bs1ffffff', { position: 2 })];
  const d = diffLayers(old, next);
  assert.deepEqual(d.rebuilt.map((e) => e.tile_url), ['/tiles/base/bs1eeeeee/{z}/{x}/{y}.png']);
  assert.equal(d.rebuilt[0], next[0]); // the new entry itself
  assert.deepEqual(d.removed, ['gone']);
  assert.deepEqual(d.added.map((e) => e.id), ['new']);
  assert.deepEqual(d.restyled.map((e) => e.id), ['dim']);
  assert.deepEqual(d.unchanged, []);
  assert.ok(!isEmpty(d));
});

test('a new tile grid under the same URLs is a rebuild too (a legacy build re-made)', () => {
  const a = [entry('base', '0')];
  const wider = entry('base', '0');
  wider.info = { ...wider.info, width: 1200, extent: [0, 0, 600, 200] };
  assert.deepEqual(diffLayers(a, [wider]).rebuilt.map((e) => e.id), ['base']);
  const renamed = entry('base', '0', { name: 'Base (HiRISE)' });
  assert.deepEqual(diffLayers(a, [renamed]).restyled.map((e) => e.id), ['base']);
});

test('LayerSync refreshes on a new layers_version only, and applies non-empty diffs', async () => {
  /** @type {LayerEntry[][]} */
  const answers = [[entry('base', 'bs1aaaaaa')], [entry('base', 'bs1bbbbbb')]];
  let fetched = 0;
  /** @type {string[][]} */
  const applied = [];
  const ls = new LayerSync([entry('base', 'bs1aaaaaa')], 3, async () => answers[fetched++],
    (d) => applied.push(d.rebuilt.map((e) => e.tile_url)), (err) => assert.fail(String(err)));
  assert.equal(ls.streamed({ layers_version: 3 }), null); // the version shown
  assert.equal(ls.streamed({}), null);                    // an event without it
  await ls.streamed({ layers_version: 4 });               // same layers: nothing to apply
  assert.deepEqual([fetched, applied.length], [1, 0]);
  await ls.streamed({ layers_version: 5 });
  assert.deepEqual(applied, [['/tiles/base/bs1bbbbbb/{z}/{x}/{y}.png']]);
  assert.equal(ls.entries[0].info.build, 'bs1bbbbbb');
  assert.equal(ls.applied, 1);
});

test('LayerSync coalesces events that arrive during a refresh into one more fetch', async () => {
  let fetched = 0;
  /** @type {(v: LayerEntry[]) => void} */
  let release = () => {};
  const ls = new LayerSync([], -1, () => {
    fetched++;
    return new Promise((resolve) => {
      release = resolve;
    });
  }, () => {}, (err) => assert.fail(String(err)));
  const first = ls.streamed({ layers_version: 1 });
  ls.streamed({ layers_version: 2 });
  ls.streamed({ layers_version: 3 });
  assert.equal(fetched, 1);
  release([entry('a', 'bs1aaaaaa')]);
  await new Promise((r) => setTimeout(r, 0));
  assert.equal(fetched, 2); // one more round for the two events that came meanwhile
  release([entry('a', 'bs1aaaaaa')]);
  await first;
  assert.equal(fetched, 2);
  assert.equal(ls.version, 3);
});

test('a failed fetch is reported and the next event tries again', async () => {
  /** @type {unknown[]} */
  const errors = [];
  let fail = true;
  const ls = new LayerSync([], 0, async () => {
    if (fail) {
      throw new Error('HTTP 503');
    }
    return [entry('a', 'bs1aaaaaa')];
  }, () => {}, (err) => errors.push(err));
  await ls.streamed({ layers_version: 1 });
  assert.equal(errors.length, 1);
  fail = false;
  await ls.streamed({ layers_version: 2 });
  assert.equal(ls.entries.length, 1);
});
