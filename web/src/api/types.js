/**
 * @module api/types
 * The shapes of the HTTP API's answers (docs/api.md) that the page reads, for JSDoc types:
 * `api/client.js` returns them, the modules that use them name them here.  Types only.
 */

/**
 * @typedef {Object} SiteFrame  `frame` of `GET /api/site` (coords.js `makeFrame`).
 * @property {number[]} origin
 * @property {{radius_m: number, lat_ts: number, lon_c: number, false_easting?: number,
 *   false_northing?: number} | null} eqc
 */

/**
 * @typedef {Object} Site  `GET /api/site`.
 * @property {string} name
 * @property {SiteFrame} frame
 * @property {number[]} extent  [xmin, ymin, xmax, ymax], site metres.
 * @property {number} version
 * @property {number} [traverse_version]
 * @property {number} [mosaics_version]
 * @property {number} [layers_version]
 * @property {import('../status.js').DemoProgress | null} [demo_progress]  `rovermap demo`'s
 *   build report (status.js BuildProgress).
 */

/**
 * @typedef {Object} LayerEntry  One of `GET /api/layers`, top first (highest position).
 * @property {string} id
 * @property {string} name
 * @property {string} kind       'image', 'dem', ...
 * @property {number} position
 * @property {boolean} visible
 * @property {number} opacity
 * @property {import('../tilegrid.js').PyramidInfo} info  Its pyramid.json.
 * @property {string} tile_url   `{z}/{x}/{y}` template.
 */

/**
 * @typedef {Object} QueryAnswer  `GET /api/query?x=&y=`: what is under a site point.
 * @property {number} x
 * @property {number} y
 * @property {number | null} [lon]
 * @property {number | null} [lat]
 * @property {{name: string, value: number | number[] | string}[]} [pixels]  Per layer.
 * @property {{name: string, value: number} | null} [elevation]  From the top DEM, if any.
 * @property {{point: number, height: number} | null} [navcam]  Navcam DEM height, if any.
 */

/**
 * @typedef {Object} TraverseJson  `GET /api/traverse` (traverse.js `fromJson` types it).
 * @property {number} version
 * @property {number} n
 * @property {number[]} reported   Flat [x0, y0, x1, y1, ...].
 * @property {number[]} corrected  Flat, after the corrections.
 * @property {number[]} sol
 * @property {number[]} site
 * @property {number[]} drive
 * @property {number[]} pairs
 * @property {Object<string, number[]>} anchors  "<idx>" -> [x, y].
 * @property {number[]} [locations]  The correctable points (older servers: absent).
 * @property {(number | null)[] | null} [reference]  The imported reference path, flat.
 * @property {Object<string, number>} [mosaic_rotations]  "<idx>" -> degrees clockwise the
 *   location's mosaic is drawn turned by (a correction with a heading; older servers: absent).
 */

/**
 * @typedef {Object} CorrectionEvent  One entry of the correction log (`GET /api/history`, an
 *   edit's `event`, the change stream's `correction` events).
 * @property {number} id
 * @property {string} ts      ISO 8601 UTC.
 * @property {string} user
 * @property {'move' | 'reset' | 'undo' | 'redo' | 'restore'} kind
 * @property {number | null} point
 * @property {number[] | null} from
 * @property {number[] | null} to
 * @property {number | null} target   The version a restore brought back.
 * @property {number | null} [heading_deg]
 * @property {boolean} [auto]         An accepted localization proposal.
 */

/** @typedef {{version: number, event: CorrectionEvent}} EditResult  An edit's answer. */

/**
 * @typedef {Object} StreamVersions  The data of a change-stream event (`GET /api/stream`).
 * @property {number} version
 * @property {number} [traverse_version]
 * @property {number} [mosaics_version]
 * @property {number} [layers_version]
 * @property {number} [proposals_version]
 * @property {CorrectionEvent} [event]  `correction` events.
 * @property {number} [prev]  `correction` events: the version the event follows (a page
 *   showing exactly that one may apply the event itself, `sync.applyCorrection`).
 */

/**
 * @typedef {Object} LocationDetails  `GET /api/locations/{idx}`.
 * @property {number} idx
 * @property {number} version
 * @property {number} sol
 * @property {number} site
 * @property {number} drive
 * @property {number} pairs
 * @property {number[]} reported
 * @property {number[]} corrected
 * @property {number[] | null} lonlat      Of the corrected position.
 * @property {boolean} anchored
 * @property {number[] | null} [reference]
 * @property {{dx: number, dy: number, distance_m: number | null} | null} [reference_offset]
 * @property {CorrectionEvent[]} history
 * @property {{kind: string, data: unknown}[]} meta
 * @property {Object<string, unknown>} props
 * @property {{draw_order: number} | null} mosaic
 */

/**
 * @typedef {Object} PlaceJson  One of `GET /api/places`.
 * @property {string} name
 * @property {string} kind
 * @property {number} x
 * @property {number} y
 * @property {number | null} [lon]
 * @property {number | null} [lat]
 * @property {Object<string, unknown>} [props]
 */

/** @typedef {import('../mosaics/planner.js').MosaicEntry} MosaicEntry  `GET /api/mosaics`. */
/** @typedef {import('../overlay.js').Plan} OverlayPlan  `GET /api/overlay`. */

export {};
