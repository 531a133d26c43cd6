/**
 * @module overlay
 * Dynamic overlaying on the client (paper III.C, issue 5): which mosaic tiles to fetch and
 * draw.  The culling itself runs on the server (`GET /api/overlay?z=&x=&y=`,
 * src/rovermap/overlay): for each map tile of the overlay grid it answers the mosaic tiles
 * that add visible data, bottom first.  This module holds the grid maths (the same as
 * src/rovermap/overlay/index.py), the direct enumeration of a mosaic's tiles (dragged mosaic,
 * "Show only this mosaic", culling off) and the client's plan cache.
 *
 * Overlay grid (`DEFAULT_GRID`, returned with every plan): tile (z, x, y) is `tile_size`
 * pixels of `res0 / 2**z` metres, counted east (x) and south (y) from `origin`, its top-left
 * corner.  A mosaic level `mz` of a pyramid with max zoom `Z` has pixels of
 * `res * 2**(Z - mz)`; the level drawn at map resolution `m` is the coarsest one at least as
 * detailed: `mz = Z - floor(log2(m / res))`, clipped to [0, Z].
 *
 * Plans are cached per map tile and "version" (the traverse version and the mosaic list the
 * page shows); a new version keeps the old plans for drawing until the new ones arrive, so
 * nothing flickers.  At most one request per map tile per version is in flight; requests of
 * tiles that left the view are aborted.
 */

/**
 * @typedef {Object} Grid
 * @property {number[]} origin  [x0, y0], top-left corner in site metres.
 * @property {number} res0      Metres per pixel at z = 0.
 * @property {number} tile_size
 */

/**
 * @typedef {Object} PlanTile  One mosaic tile of an overlay plan.
 * @property {number} point  The mosaic's traverse location.
 * @property {number} z
 * @property {number} x
 * @property {number} y
 * @property {string} url    Its tile URL.
 */

/**
 * @typedef {Object} Plan  `GET /api/overlay?z=&x=&y=`: the mosaic tiles to draw in one
 *   overlay-grid tile, bottom first (paper III.C).
 * @property {PlanTile[]} tiles
 * @property {Grid} [grid]  The overlay grid (the server's; DEFAULT_GRID unless configured).
 */

/** The server's `DEFAULT_GRID` (src/rovermap/overlay/index.py MapGrid()): 1 cm at z = 15. */
export const DEFAULT_GRID = Object.freeze({ origin: [-41943.04, 41943.04], res0: 327.68,
  tile_size: 256 });

/** Finest overlay level asked for (0.3 mm pixels: far beyond any mosaic). */
export const MAX_GRID_Z = 20;

const EPS = 1e-9;

/**
 * Resolution of grid level z.
 * @param {Grid} grid
 * @param {number} z
 * @returns {number}
 */
export function gridResolution(grid, z) {
  return grid.res0 / 2 ** z;
}

/**
 * The overlay level for a view resolution: the nearest in log scale, clipped to
 * [0, MAX_GRID_Z].
 * @param {Grid} grid
 * @param {number} resolution  View metres per pixel.
 * @returns {number}
 */
export function gridZ(grid, resolution) {
  const z = Math.round(Math.log2(grid.res0 / resolution));
  return Math.min(MAX_GRID_Z, Math.max(0, z));
}

/**
 * Bounds [xmin, ymin, xmax, ymax] of grid tile (z, x, y).
 * @param {Grid} grid
 * @param {number} z
 * @param {number} x
 * @param {number} y
 * @returns {number[]}
 */
export function gridTileBounds(grid, z, x, y) {
  const s = grid.tile_size * gridResolution(grid, z);
  const x0 = grid.origin[0] + x * s;
  const y1 = grid.origin[1] - y * s;
  return [x0, y1 - s, x0 + s, y1];
}

/**
 * The grid tiles (z, x, y) whose area meets box `b`, row by row from the north-west.
 * @param {Grid} grid
 * @param {number} z
 * @param {number[]} b  [xmin, ymin, xmax, ymax]
 * @returns {number[][]}  [[z, x, y], ...]
 */
export function gridTilesIn(grid, z, b) {
  const s = grid.tile_size * gridResolution(grid, z);
  const x0 = Math.floor((b[0] - grid.origin[0]) / s + EPS);
  const x1 = Math.ceil((b[2] - grid.origin[0]) / s - EPS) - 1;
  const y0 = Math.floor((grid.origin[1] - b[3]) / s + EPS);
  const y1 = Math.ceil((grid.origin[1] - b[1]) / s - EPS) - 1;
  const out = [];
  for (let y = y0; y <= y1; y++) {
    for (let x = x0; x <= x1; x++) {
      out.push([z, x, y]);
    }
  }
  return out;
}

/**
 * The mosaic level drawn at map resolution m ("finer": the coarsest level at least as
 * detailed as the map), as the server's `choose_level`.
 * @param {{resolution: number, max_zoom: number}} info  The mosaic's pyramid.json.
 * @param {number} m  Map metres per pixel.
 * @returns {number}
 */
export function chooseLevel(info, m) {
  const step = Math.floor(Math.log2(m / info.resolution) + EPS);
  return Math.min(info.max_zoom, Math.max(0, info.max_zoom - step));
}

/**
 * Footprint of mosaic tile (mz, mx, my) with the mosaic placed at (px, py).
 * @param {import('./tilegrid.js').PyramidInfo} info
 * @param {number} px
 * @param {number} py
 * @param {number} mz
 * @param {number} mx
 * @param {number} my
 * @returns {number[]} [xmin, ymin, xmax, ymax]
 */
export function mosaicTileBounds(info, px, py, mz, mx, my) {
  const s = info.tile_size * info.resolution * 2 ** (info.max_zoom - mz);
  const x0 = px + info.extent[0];
  const y1 = py + info.extent[3];
  return [x0 + mx * s, y1 - (my + 1) * s, x0 + (mx + 1) * s, y1 - my * s];
}

/**
 * Every level-mz tile of a mosaic placed at (px, py) that meets box b and exists in the
 * pyramid (what a client without culling draws).
 * @param {import('./tilegrid.js').PyramidInfo} info
 * @param {number} px
 * @param {number} py
 * @param {number} mz
 * @param {number[]} b
 * @returns {number[][]}  [[mz, mx, my], ...]
 */
export function mosaicTilesIn(info, px, py, mz, b) {
  const k = 2 ** (info.max_zoom - mz);
  const s = info.tile_size * info.resolution * k;
  const nx = Math.ceil(Math.ceil(info.width / k) / info.tile_size);
  const ny = Math.ceil(Math.ceil(info.height / k) / info.tile_size);
  const x0 = px + info.extent[0];
  const y1 = py + info.extent[3];
  const mx0 = Math.max(0, Math.floor((b[0] - x0) / s + EPS));
  const mx1 = Math.min(nx - 1, Math.ceil((b[2] - x0) / s - EPS) - 1);
  const my0 = Math.max(0, Math.floor((y1 - b[3]) / s + EPS));
  const my1 = Math.min(ny - 1, Math.ceil((y1 - b[1]) / s - EPS) - 1);
  const out = [];
  for (let my = my0; my <= my1; my++) {
    for (let mx = mx0; mx <= mx1; mx++) {
      out.push([mz, mx, my]);
    }
  }
  return out;
}

/**
 * The union of several plans' tiles, each once, in draw order: by the mosaics' rank in the
 * stack (`rank(point)`, bottom first), then as listed.  Within one plan tiles are bottom first
 * and tiles of one mosaic never overlap, so this is the plans' own order.
 * @template {{point: number, url: string}} T
 * @param {Iterable<{tiles: T[]}>} plans
 * @param {(point: number) => number} rank
 * @returns {T[]}
 */
export function unionPlans(plans, rank) {
  /** @type {Map<string, {t: T, k: number}>} */
  const seen = new Map();
  let k = 0;
  for (const p of plans) {
    for (const t of p.tiles) {
      const key = t.url;
      if (!seen.has(key)) {
        seen.set(key, { t, k: k++ });
      }
    }
  }
  return [...seen.values()]
    .sort((a, b) => (rank(a.t.point) - rank(b.t.point)) || (a.k - b.k))
    .map((e) => e.t);
}

/**
 * The plans of the overlay grid's tiles, fetched on demand and cached per version.
 */
export class PlanCache {
  /**
   * @param {(z: number, x: number, y: number, signal: AbortSignal, without: number)
   *   => Promise<Plan>} fetchPlan  `without` < 0: the ordinary plan
   * @param {() => void} onChange  A plan arrived (redraw).
   */
  constructor(fetchPlan, onChange) {
    this.fetchPlan = fetchPlan;
    this.onChange = onChange;
    /** @type {string} The version plans are fetched for. */
    this.version = '';
    /** @type {Map<string, {plan: Plan, version: string}>} Latest plan per map tile. */
    this.plans = new Map();
    /** @type {Map<string, {ctl: AbortController, version: string}>} In flight. */
    this.pending = new Map();
    /** @type {Grid} */
    this.grid = DEFAULT_GRID;
    /** Requests sent (tests, benchmark). */
    this.requests = 0;
    /** Requests that failed (not aborted). */
    this.errors = 0;
    /** @type {Map<string, string>} Map tile -> version whose request failed (not retried). */
    this.failed = new Map();
  }

  /**
   * A new version: the cached plans become stale (still drawn until replaced).
   * @param {string} version
   * @returns {boolean} True when it changed.
   */
  setVersion(version) {
    if (version === this.version) {
      return false;
    }
    this.version = version;
    for (const p of this.pending.values()) {
      p.ctl.abort();
    }
    this.pending.clear();
    for (const key of this.plans.keys()) {
      if (key.includes('/w')) {
        this.plans.delete(key); // "without" plans are of one drag: never drawn stale
      }
    }
    return true;
  }

  /** True while requests are in flight. */
  get busy() {
    return this.pending.size > 0;
  }

  /**
   * The plans for grid tiles `keys` ([[z, x, y], ...]): the best one known for each (fresh or
   * stale); fetches what is missing or stale and aborts requests for tiles not asked for.
   * @param {number[][]} tiles
   * @param {number} [without]  A location being dragged (-1: none): where a plan draws its
   *   mosaic, the plan without it (`GET /api/overlay?...&without=`) is used once it is here.
   * @returns {{plans: Plan[], complete: boolean}}  complete: every plan is fresh.
   */
  want(tiles, without = -1) {
    const wanted = new Set();
    const out = [];
    let complete = true;
    const ask = (/** @type {string} */ key, /** @type {number[]} */ [z, x, y], w = -1) => {
      if (!this.pending.has(key) && this.failed.get(key) !== this.version) {
        this.request_(key, z, x, y, w);
      }
    };
    for (const t of tiles) {
      const key = `${t[0]}/${t[1]}/${t[2]}`;
      wanted.add(key);
      const have = this.plans.get(key);
      if (!have || have.version !== this.version) {
        complete = false;
        ask(key, t);
      }
      if (!have) {
        continue;
      }
      // The dragged location's mosaic is drawn by the page itself (half transparent, on
      // top): where the plan draws it, what it hid must show, so ask for the plan without it
      // and draw the ordinary one until that arrives.
      if (without >= 0 && have.plan.tiles.some((e) => e.point === without)) {
        const wkey = `${key}/w${without}`;
        wanted.add(wkey);
        const w = this.plans.get(wkey);
        if (w && w.version === this.version) {
          out.push(w.plan);
          continue;
        }
        complete = false;
        ask(wkey, t, without);
      }
      out.push(have.plan);
    }
    for (const [key, p] of this.pending) {
      if (!wanted.has(key)) {
        p.ctl.abort();
        this.pending.delete(key);
      }
    }
    return { plans: out, complete };
  }

  /**
   * @param {string} key
   * @param {number} z
   * @param {number} x
   * @param {number} y
   * @param {number} without
   */
  request_(key, z, x, y, without) {
    const ctl = new AbortController();
    const version = this.version;
    const entry = { ctl, version };
    this.pending.set(key, entry);
    this.requests++;
    this.fetchPlan(z, x, y, ctl.signal, without).then((plan) => {
      if (this.pending.get(key) === entry) {
        this.pending.delete(key);
      }
      if (ctl.signal.aborted) {
        return;
      }
      if (plan.grid) {
        this.grid = plan.grid;
      }
      this.plans.set(key, { plan, version });
      this.onChange();
    }, (err) => {
      if (this.pending.get(key) === entry) {
        this.pending.delete(key);
      }
      if (!ctl.signal.aborted && err?.name !== 'AbortError') {
        this.errors++;
        this.failed.set(key, version);
        console.error(`overlay plan ${key}:`, err);
      }
      this.onChange();
    });
  }

  /** Forget everything (a new mosaic list). */
  clear() {
    for (const p of this.pending.values()) {
      p.ctl.abort();
    }
    this.pending.clear();
    this.plans.clear();
    this.failed.clear();
  }
}
