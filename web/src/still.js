/**
 * @module still
 * Leave the basemap canvas untouched on frames where nothing it shows changed.
 *
 * OpenLayers redraws every layer on every map render: dragging a traverse location re-renders
 * the map 60 times a second, and each time the tile layers clear and redraw their shared
 * full-size canvas with the very same tiles.  The browser then uploads that unchanged canvas
 * to the compositor again, which in headless Chromium (software compositing) costs as much as
 * the whole re-bend (docs: issue 3, `benchmarks/drag_fps.py --trace`).  A {@link StillGroup}
 * holds the tile layers that share one canvas and decides, once per frame, whether all of them
 * would draw exactly what they drew last frame: same view centre, resolution, rotation, size
 * and pixel ratio, same layer states (visibility, opacity, z-index, order), no layer or source
 * revision, and every layer's previous frame complete (all its tiles loaded, no transition).
 * Then every member returns last frame's element without drawing, so the canvas bitmap stays
 * the same and is not re-uploaded.  All or none: members share the canvas, so one member
 * redrawing on top of a kept canvas would paint twice.
 */
import TileLayer from 'ol/layer/Tile.js';
import { getUid } from 'ol/util.js';

/** @typedef {TileLayer<import('ol/source/Tile.js').default>} BasemapLayer  A member. */
/** @typedef {import('ol/Map.js').FrameState} FrameState */

/**
 * What a member's picture depends on in one frame, as numbers.
 * @param {FrameState} frameState
 * @param {BasemapLayer[]} layers  The group's members.
 * @returns {number[]}
 */
export function frameKey(frameState, layers) {
  const vs = frameState.viewState;
  const key = [vs.center[0], vs.center[1], vs.resolution, vs.rotation,
    frameState.size[0], frameState.size[1], frameState.pixelRatio];
  const states = frameState.layerStatesArray;
  for (const layer of layers) {
    const i = states.findIndex((s) => s.layer === layer);
    const s = i < 0 ? null : states[i];
    const source = layer.getSource();
    key.push(i, s && s.visible ? 1 : 0, s ? s.opacity : -1, s ? s.zIndex ?? 0 : 0,
      layer.getRevision(), source ? source.getRevision() : -1);
  }
  return key;
}

/**
 * @param {number[] | null} a
 * @param {number[]} b
 * @returns {boolean}
 */
function same(a, b) {
  if (!a || a.length !== b.length) {
    return false;
  }
  for (let i = 0; i < a.length; i++) {
    if (a[i] !== b[i]) {
      return false;
    }
  }
  return true;
}

/** Tile layers sharing one canvas that skip redrawing together. */
export class StillGroup {
  constructor() {
    /** @type {BasemapLayer[]} */
    this.layers = [];
    /** Frame index the decision was made for. */
    this.frame = -1;
    /** This frame: keep the canvas (no member draws). */
    this.keep = false;
    /** @type {number[] | null} The key of the last frame the members drew. */
    this.key = null;
    /** False when a member's last drawn frame was incomplete (tiles loading, transitions). */
    this.complete = false;
    /** @type {Map<string, HTMLElement | null>} What each member returned last frame. */
    this.elements = new Map();
    /** Frames kept and frames drawn (tests and benchmarks). */
    this.kept = 0;
    this.drawn = 0;
  }

  /** @param {BasemapLayer} layer */
  add(layer) {
    this.layers.push(layer);
    this.key = null;
  }

  /** Forget the last frame: the next one draws. */
  invalidate() {
    this.key = null;
  }

  /**
   * Render one member (called from {@link StillTileLayer#render}).
   * @param {BasemapLayer} layer
   * @param {FrameState} frameState
   * @param {() => HTMLElement | null} draw  The layer's own render.
   * @returns {HTMLElement | null}
   */
  render(layer, frameState, draw) {
    if (frameState.index !== this.frame) {
      this.frame = frameState.index;
      const key = frameKey(frameState, this.layers);
      this.keep = this.complete && same(this.key, key);
      if (this.keep) {
        this.kept++;
      } else {
        this.drawn++;
        this.key = key;
        this.complete = true;
      }
    }
    const uid = getUid(layer);
    if (this.keep) {
      return this.elements.get(uid) ?? null;
    }
    const animating = frameState.animate;
    const element = draw();
    const renderer = layer.getRenderer();
    if (!renderer || ('renderComplete' in renderer && renderer.renderComplete === false) || (frameState.animate && !animating)) {
      this.complete = false;
    }
    this.elements.set(uid, element);
    return element;
  }
}

/**
 * An `ol/layer/Tile` that belongs to a {@link StillGroup}.
 * @template {import('ol/source/Tile.js').default} [S=import('ol/source/Tile.js').default]
 * @extends {TileLayer<S>}
 */
export class StillTileLayer extends TileLayer {
  /**
   * @param {import('ol/layer/BaseTile.js').Options<S> & {group: StillGroup}} options
   */
  constructor(options) {
    const { group, ...rest } = options;
    super(rest);
    this.group = group;
    group.add(this);
  }

  /**
   * @param {FrameState} frameState
   * @param {HTMLElement} target
   * @returns {HTMLElement | null}
   */
  render(frameState, target) {
    return this.group.render(this, frameState, () => super.render(frameState, target));
  }

  /** Not drawn this frame (hidden or out of range): the group's canvas changes. */
  unrender() {
    super.unrender();
    this.group.elements.delete(getUid(this));
  }
}
