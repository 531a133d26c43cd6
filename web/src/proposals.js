/**
 * @module proposals
 * Localization proposals (issue 13): for each open proposal a ghost of the location's Navcam
 * mosaic at the proposed pose (half transparent, rotated by the proposed heading change) and an
 * arrow from where the location is drawn now; "Suggest position", "Suggest all", accept (an
 * ordinary, undoable correction marked automatic, sent through {@link module:sync}) and reject.
 * The API: `GET /api/proposals`, `POST /api/locations/{point}/suggest`,
 * `POST /api/proposals/suggest-all`, `POST /api/proposals/{point}/accept|reject`.
 */
import Feature from 'ol/Feature.js';
import Point from 'ol/geom/Point.js';
import LineString from 'ol/geom/LineString.js';
import VectorLayer from 'ol/layer/Vector.js';
import VectorSource from 'ol/source/Vector.js';
import { Style, Stroke, Fill, RegularShape, Text } from 'ol/style.js';
import * as api from './api/client.js';
import { turnAbout } from './mosaics/rotation.js';

/** z-index of the proposals layer (above the mosaics and the path, below tool marks). */
export const PROPOSALS_Z = 2400;

/**
 * @typedef {Object} Proposal
 * @property {number} point
 * @property {number} x                   Proposed position, site metres.
 * @property {number} y
 * @property {number | null} heading_deg  Proposed rover heading, degrees clockwise from north.
 * @property {number | null} rotation_deg Proposed rotation of the mosaic (degrees clockwise).
 * @property {number} confidence          In [0, 1].
 * @property {boolean} confident          The tool's own accept rule.
 * @property {'open' | 'accepted' | 'rejected'} status
 * @property {string} created
 * @property {number[] | null} from       Where the location is drawn now.
 */

/**
 * @typedef {Object} Batch
 * @property {boolean} running
 * @property {number} done
 * @property {number} total
 * @property {{point: number, error: string}[]} failed
 */

/** @typedef {{proposals: Proposal[], batch: Batch, proposals_version?: number}} ProposalList */

/**
 * @typedef {Object} Ghost   The coarsest tile of a location's mosaic pyramid.
 * @property {string} path    Server path of tile 0/0/0.
 * @property {number} left    West edge of the tile, metres from the location.
 * @property {number} top     North edge, metres from the location.
 * @property {number} size    Side of the tile, metres.
 */

/**
 * @typedef {Object} Editor   What accepting needs from the shared edit state (the page's Sync).
 * @property {(what: string, send: (base: number) => Promise<{version: number}>) =>
 *   Promise<boolean>} edit
 * @property {(v: StreamVersions) => void} [onStream]  The change stream's hook: the controller
 *   chains itself onto it and reloads when `proposals_version` (or, with open proposals, the
 *   corrections `version`, which moves their arrows' tails) changes.
 */

/**
 * @typedef {Object} StreamVersions  The counters of a change-stream event (GET /api/stream).
 * @property {number} [version]
 * @property {number} [proposals_version]
 */

/** @returns {Promise<ProposalList>} */
export const getProposals = () => api.request('GET', '/api/proposals?status=open');

/**
 * @param {number} point
 * @returns {Promise<Proposal>}
 */
export const suggest = (point) => api.request('POST', `/api/locations/${point}/suggest`, {});

/** @returns {Promise<Batch>} */
export const suggestAll = () => api.request('POST', '/api/proposals/suggest-all', {});

/**
 * @param {number} point
 * @param {number} baseVersion
 * @returns {Promise<{version: number}>}
 */
export const acceptProposal = (point, baseVersion) =>
  api.request('POST', `/api/proposals/${point}/accept`, { base_version: baseVersion });

/**
 * @param {number} point
 * @returns {Promise<{point: number, status: string}>}
 */
export const rejectProposal = (point) =>
  api.request('POST', `/api/proposals/${point}/reject`, {});

/**
 * The ghost tile of a mosaic from its `GET /api/mosaics` entry (level 0 holds the whole image in
 * one tile from the extent's top-left corner; docs/api.md, pyramid.json).
 * @param {{tile_url: string, info: {extent: number[], resolution: number, max_zoom: number,
 *   tile_size: number}}} m
 * @returns {Ghost}
 */
export function ghostOf(m) {
  const { extent, resolution, max_zoom: z, tile_size: ts } = m.info;
  const path = m.tile_url.replace('{z}', '0').replace('{x}', '0').replace('{y}', '0');
  return { path, left: extent[0], top: extent[3], size: ts * resolution * 2 ** z };
}

/**
 * Screen angle (radians, canvas convention: clockwise from +x, y down) of the arrow from `a` to
 * `b` (site metres, y north), for its head.
 * @param {number[]} a
 * @param {number[]} b
 * @returns {number}
 */
export function arrowAngle(a, b) {
  return Math.atan2(-(b[1] - a[1]), b[0] - a[0]);
}

/**
 * Rotation (radians clockwise, OpenLayers' convention) that turns an upward-pointing triangle
 * into the head of the arrow from `a` to `b`.
 * @param {number[]} a
 * @param {number[]} b
 * @returns {number}
 */
export function headRotation(a, b) {
  return arrowAngle(a, b) + Math.PI / 2;
}

/** The proposals layer and the actions on proposals. */
export class ProposalsController {
  /**
   * @param {import('ol/Map.js').default} map
   * @param {Editor} editor
   * @param {(what: string, err: unknown) => void} fail
   * @param {() => void} changed  Called when the proposals change (e.g. refresh the details).
   */
  constructor(map, editor, fail, changed) {
    this.editor = editor;
    this.fail = fail;
    this.changed = changed;
    /** @type {Map<number, Proposal>} */
    this.byPoint = new Map();
    /** @type {Map<number, Ghost>} */
    this.ghosts = new Map();
    /** @type {Map<number, ImageBitmap | null>} null: being fetched or failed. */
    this.images = new Map();
    /** @type {Batch | null} */
    this.batch = null;
    /** @type {VectorSource<Feature<Point | LineString>>} */
    this.source = new VectorSource();
    this.layer = new VectorLayer({ source: this.source, zIndex: PROPOSALS_Z });
    map.addLayer(this.layer);
    /** @type {number} The `proposals_version` of the list shown (-1: none yet). */
    this.version = -1;
    /** @type {number} The corrections version last streamed (-1: none yet). */
    this.correctionsVersion = -1;
    /** @type {Promise<void> | null} */
    this.loading_ = null;
    this.again_ = false;
    /** Number of loads done (tests). */
    this.loads = 0;
    if (editor.onStream) {
      const before = editor.onStream;
      editor.onStream = (v) => {
        before(v);
        this.streamed(v);
      };
    }
  }

  /**
   * A change-stream event: reload when the proposals changed (another user or process
   * suggested, accepted or rejected one) or, with open proposals shown, when the corrections
   * moved the locations their arrows start from.
   * @param {StreamVersions} v
   */
  streamed(v) {
    const pv = v.proposals_version;
    const cv = v.version;
    const moved = cv !== undefined && this.correctionsVersion >= 0 &&
      cv !== this.correctionsVersion && this.byPoint.size > 0;
    if (cv !== undefined) {
      this.correctionsVersion = cv;
    }
    if ((pv !== undefined && pv !== this.version) || moved) {
      this.load();
    }
  }

  /**
   * The open proposal of a location.
   * @param {number} point
   * @returns {Proposal | undefined}
   */
  get(point) {
    return this.byPoint.get(point);
  }

  /**
   * Reload the open proposals (and the mosaics' ghost tiles) and redraw; concurrent calls
   * coalesce into one more load after the running one.
   * @returns {Promise<void>}
   */
  load() {
    if (this.loading_) {
      this.again_ = true;
      return this.loading_;
    }
    this.loading_ = (async () => {
      try {
        do {
          this.again_ = false;
          await this.load_();
        } while (this.again_);
      } finally {
        this.loading_ = null;
      }
    })();
    return this.loading_;
  }

  /** One load. */
  async load_() {
    try {
      const [list, mosaics] = await Promise.all([getProposals(), api.getMosaics()]);
      for (const m of /** @type {Parameters<typeof ghostOf>[0][] & {point: number}[]} */ (
        mosaics)) {
        this.ghosts.set(m.point, ghostOf(m));
      }
      this.batch = list.batch;
      if (list.proposals_version !== undefined) {
        this.version = list.proposals_version;
      }
      this.byPoint = new Map(list.proposals.map((p) => [p.point, p]));
      this.loads++;
      this.draw_();
      this.changed();
    } catch (err) {
      this.fail('load the position suggestions', err);
    }
  }

  /**
   * "Suggest position": register one location now.
   * @param {number} point
   */
  async suggest(point) {
    try {
      await suggest(point);
    } catch (err) {
      this.fail(`suggest a position for location ${point}`, err);
    }
    await this.load();
  }

  /** "Suggest all": start the batch on the server and follow it until it is done. */
  async suggestAll() {
    try {
      this.batch = await suggestAll();
    } catch (err) {
      if (!(err instanceof api.ApiError && err.conflict)) { // 409: one already runs
        this.fail('suggest positions for every location', err);
        return;
      }
    }
    this.changed();
    for (;;) {
      await new Promise((resolve) => setTimeout(resolve, 1000));
      await this.load();
      if (!this.batch || !this.batch.running) {
        break;
      }
    }
  }

  /**
   * Accept a proposal: an ordinary correction (undoable, attributed, marked automatic).
   * @param {number} point
   */
  async accept(point) {
    await this.editor.edit(`the suggested position of location ${point}`,
      (base) => acceptProposal(point, base));
    await this.load();
  }

  /**
   * Reject (hide) a proposal.
   * @param {number} point
   */
  async reject(point) {
    try {
      await rejectProposal(point);
    } catch (err) {
      this.fail(`reject the suggestion for location ${point}`, err);
    }
    await this.load();
  }

  /** Rebuild the features: a ghost and an arrow per open proposal. */
  draw_() {
    this.source.clear();
    /** @type {Feature<Point | LineString>[]} */
    const feats = [];
    for (const p of this.byPoint.values()) {
      const ghost = new Feature({ geometry: new Point([p.x, p.y]) });
      ghost.setStyle(this.ghostStyle_(p));
      feats.push(ghost);
      if (p.from) {
        const arrow = new Feature({ geometry: new LineString([p.from, [p.x, p.y]]) });
        arrow.setStyle(arrowStyle(p.from, [p.x, p.y], p));
        feats.push(arrow);
      }
    }
    this.source.addFeatures(feats);
  }

  /**
   * The ghost: the mosaic's coarsest tile drawn at the proposed pose (a dashed square until it
   * has loaded, or without a mosaic).
   * @param {Proposal} p
   * @returns {Style}
   */
  ghostStyle_(p) {
    const g = this.ghosts.get(p.point);
    if (g && !this.images.has(p.point)) {
      this.images.set(p.point, null);
      api.getImage(g.path).then((bmp) => {
        this.images.set(p.point, bmp);
        this.layer.changed();
      }).catch(() => { /* the dashed outline stays */ });
    }
    const rot = p.rotation_deg ?? 0; // degrees clockwise, as the mosaics (mosaics/rotation.js)
    const colour = p.confident ? 'rgba(105, 240, 174, 0.95)' : 'rgba(255, 171, 64, 0.95)';
    return new Style({
      renderer: (coords, state) => {
        const ctx = state.context;
        const c = /** @type {number[]} */ (coords);
        const k = state.pixelRatio / state.resolution; // pixels per metre
        const left = g ? g.left : -15;
        const top = g ? g.top : 15;
        const size = g ? g.size : 30;
        ctx.save();
        turnAbout(ctx, c[0], c[1], rot); // the same turn as the mosaics layer's (painter.js)
        const img = this.images.get(p.point);
        if (img) {
          ctx.globalAlpha = 0.55;
          ctx.drawImage(img, left * k, -top * k, size * k, size * k);
          ctx.globalAlpha = 1;
        }
        ctx.strokeStyle = colour;
        ctx.lineWidth = 1.5 * state.pixelRatio;
        ctx.setLineDash([6 * state.pixelRatio, 4 * state.pixelRatio]);
        ctx.beginPath();
        ctx.arc(0, 0, 15 * k, 0, 2 * Math.PI);
        ctx.stroke();
        ctx.setLineDash([]);
        ctx.beginPath(); // the proposed heading: a tick toward north of the rotated frame
        ctx.moveTo(0, 0);
        ctx.lineTo(0, -3 * k);
        ctx.stroke();
        ctx.restore();
      },
    });
  }
}

/**
 * The arrow from the current to the proposed position, its head at the proposal, labelled
 * with the confidence.
 * @param {number[]} from
 * @param {number[]} to
 * @param {Proposal} p
 * @returns {Style[]}
 */
function arrowStyle(from, to, p) {
  const colour = p.confident ? '#69f0ae' : '#ffab40';
  const head = new Style({
    geometry: new Point(to),
    image: new RegularShape({
      points: 3, radius: 7, fill: new Fill({ color: colour }),
      stroke: new Stroke({ color: '#000', width: 1 }),
      rotation: headRotation(from, to), rotateWithView: false,
    }),
    text: new Text({
      text: `${Math.round(p.confidence * 100)} %${p.confident ? '' : ' (not confident)'}`,
      offsetY: -16, font: '600 12px system-ui, sans-serif', fill: new Fill({ color: '#fff' }),
      stroke: new Stroke({ color: 'rgba(0,0,0,0.85)', width: 3 }),
    }),
  });
  return [new Style({ stroke: new Stroke({ color: colour, width: 2, lineDash: [8, 4] }) }), head];
}
