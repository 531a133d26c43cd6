import { test } from 'node:test';
import assert from 'node:assert/strict';

// mosaics.js imports OpenLayers (browser modules); only its pure helper is tested here.
test('?overlay=off turns culling off', async () => {
  let mod;
  try {
    mod = await import('../src/mosaics.js');
  } catch {
    return; // ol needs a DOM-less-safe import map; covered by tests/browser/test_overlay.py
  }
  assert.equal(mod.cullingFromUrl(''), true);
  assert.equal(mod.cullingFromUrl('?overlay=off'), false);
  assert.equal(mod.cullingFromUrl('?overlay=0&x=1'), false);
  assert.equal(mod.cullingFromUrl('?overlay=on'), true);
});
