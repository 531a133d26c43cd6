// StillGroup: the basemap canvas is kept only on frames where nothing it shows changed.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { StillGroup, frameKey } from '../src/still.js';

let uid = 0;
/** A stand-in for an ol/layer/Tile with what the group reads (revision, source, renderer). */
function fakeLayer() {
  const layer = {
    ol_uid: String(++uid),
    rev: 0,
    srcRev: 0,
    renderer: { renderComplete: true },
    draws: 0,
    getRevision() { return this.rev; },
    getSource() { return { getRevision: () => layer.srcRev }; },
    getRenderer() { return this.renderer; },
  };
  return layer;
}

function frame(index, layers, over = {}) {
  return {
    index,
    animate: false,
    viewState: { center: [10, 20], resolution: 0.25, rotation: 0, ...(over.viewState || {}) },
    size: over.size || [800, 600],
    pixelRatio: 1,
    layerStatesArray: layers.map((layer, i) => ({ layer, visible: true, opacity: 1, zIndex: i,
      ...(over.state || {}) })),
  };
}

/** Render every layer of a frame as the Composite renderer does; returns the elements. */
function renderFrame(group, layers, fs, el = 'canvas') {
  return layers.map((l) => group.render(/** @type {any} */ (l), fs, () => {
    l.draws++;
    return /** @type {any} */ (el);
  }));
}

test('an unchanged frame keeps the canvas; the elements are those of the last frame', () => {
  const g = new StillGroup();
  const layers = [fakeLayer(), fakeLayer()];
  layers.forEach((l) => g.add(/** @type {any} */ (l)));
  assert.deepEqual(renderFrame(g, layers, frame(1, layers)), ['canvas', 'canvas']);
  assert.deepEqual(renderFrame(g, layers, frame(2, layers), 'other'), ['canvas', 'canvas']);
  assert.equal(layers[0].draws, 1);
  assert.equal(layers[1].draws, 1);
  assert.equal(g.kept, 1);
  assert.equal(g.drawn, 1);
});

test('any change to view, size, layer state or revision redraws every member', () => {
  const changes = [
    { viewState: { center: [10.001, 20] } },
    { viewState: { resolution: 0.5 } },
    { size: [801, 600] },
    { state: { opacity: 0.5 } },
    { state: { visible: false } },
  ];
  for (const over of changes) {
    const g = new StillGroup();
    const layers = [fakeLayer(), fakeLayer()];
    layers.forEach((l) => g.add(/** @type {any} */ (l)));
    renderFrame(g, layers, frame(1, layers));
    renderFrame(g, layers, frame(2, layers, over));
    assert.deepEqual(layers.map((l) => l.draws), [2, 2], JSON.stringify(over));
  }
  for (const field of ['rev', 'srcRev']) {
    const g = new StillGroup();
    const layers = [fakeLayer(), fakeLayer()];
    layers.forEach((l) => g.add(/** @type {any} */ (l)));
    renderFrame(g, layers, frame(1, layers));
    layers[1][field]++;
    renderFrame(g, layers, frame(2, layers));
    assert.deepEqual(layers.map((l) => l.draws), [2, 2], field);
  }
});

test('an incomplete frame (tiles loading) is drawn again, all or none', () => {
  const g = new StillGroup();
  const layers = [fakeLayer(), fakeLayer()];
  layers.forEach((l) => g.add(/** @type {any} */ (l)));
  layers[1].renderer.renderComplete = false;
  renderFrame(g, layers, frame(1, layers));
  renderFrame(g, layers, frame(2, layers));       // still loading: both draw
  assert.deepEqual(layers.map((l) => l.draws), [2, 2]);
  layers[1].renderer.renderComplete = true;
  renderFrame(g, layers, frame(3, layers));       // complete now: drawn once more
  renderFrame(g, layers, frame(4, layers));       // then kept
  assert.deepEqual(layers.map((l) => l.draws), [3, 3]);
  g.invalidate();
  renderFrame(g, layers, frame(5, layers));
  assert.deepEqual(layers.map((l) => l.draws), [4, 4]);
});

test('a member that starts an animation makes the next frame draw', () => {
  const g = new StillGroup();
  const layers = [fakeLayer()];
  g.add(/** @type {any} */ (layers[0]));
  const fs = frame(1, layers);
  g.render(/** @type {any} */ (layers[0]), fs, () => { fs.animate = true; return null; });
  renderFrame(g, layers, frame(2, layers));
  assert.equal(layers[0].draws, 1);
});

test('frameKey lists the view and every member', () => {
  const layers = [fakeLayer(), fakeLayer()];
  const k = frameKey(frame(1, layers), /** @type {any} */ (layers));
  assert.equal(k.length, 7 + 6 * layers.length);
  const missing = frameKey(frame(1, [layers[0]]), /** @type {any} */ (layers));
  assert.equal(missing[7 + 6], -1); // the second layer is not in the frame
});
