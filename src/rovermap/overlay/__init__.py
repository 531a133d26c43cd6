"""Dynamic overlay of Navcam mosaics (paper, section III.C): draw only the mosaic tiles that add
visible data.

Pipeline, per map tile of the overlay grid (:class:`MapGrid`):

1. :mod:`.index` -- footprints: each mosaic placed at its location's current position plus its
   pyramid's relative extent, in an STRtree; the candidate mosaic tiles follow from the pyramid
   grid (docs/api.md).
2. :mod:`.cull` -- coverage culling, top-most first: binarize, subtract what is drawn, erode,
   draw if anything is left; stop when the map tile is covered (:class:`CoverageCuller`).
3. :mod:`.cache` -- masks precomputed per mosaic (``masks.npz`` beside ``pyramid.json``,
   :func:`build_masks`, LRU :class:`MaskStore`) and plans cached per map tile
   (:class:`OverlayCache`) with spatial invalidation.
4. :mod:`.plan` -- :func:`plan_tile` (pure) and :func:`overlay_plan` (the server's entry);
   :mod:`.kernel` -- the culling loop of a plan compiled with numba (the same plans; numba is
   imported only when a server warms it up, :func:`~.plan.warm_kernel`).

**Where it runs: on the server**, decided by ``benchmarks/overlay.py`` (320 synthetic mosaics
of 30 m at 4 cm in 200 x 200 m, 1024 x 1024 px views, a loaded 2-core machine):

* an uncached plan costs 4-15 ms per 256 px map tile (median; numpy, one core; since
  session 5's one-read masks and packed-row culling, 5.5 ms on average over the 137 map tiles
  of ``benchmarks/team.py``'s cold pass, quiet machine; since session 6's culling on
  big-integer bitsets, :class:`CoverageCuller`, 1.4 ms of plan work with the masks loaded,
  2.5 ms before, load 2-6; since session 7's compiled loop, :mod:`.kernel`, 0.35 ms per cold
  plan in process against 1.55-1.75 ms, load 0.5), a cached one 0.1-0.25 ms, and its JSON is about
  1.2-1.7 KB;
* culling in the browser would first need the masks of every mosaic in view: 2.1-2.3 MB of
  ``masks.npz`` for the sequence, half the 4.4 MB of tiles the culled client fetches in it and
  most of the 3.5 MB that culling saves, plus a JavaScript port of the pipeline running the
  same 4-15 ms per map tile on the user's machine;
* the server already holds what invalidates plans (reorders, corrections, downlinks).

So the server answers ``GET /api/overlay?z=&x=&y=`` (:func:`overlay_plan`) per map tile of the
overlay grid (:data:`DEFAULT_GRID`, returned with every plan); the browser draws exactly the
listed mosaic tiles, bottom first, and keeps a plan (and the map tile it composited from it)
until the next ``version`` event.  Drawing each plan clipped to its map tile, or the union of
the plans of the visible map tiles in draw order, are both within the tolerance (the union only
adds tiles, in the right order).

**What culling buys** depends on how deeply the mosaics overlap.  The erosion-3 culler is within
a few per cent of the exact-visibility bound (the tiles that show at least one pixel, which any
renderer of the same picture must fetch): at 320 mosaics in 200 x 200 m, 1.8x fewer tiles
fetched (2.5x fewer drawn) with 0.01 % of pixels different; 3.4-4.7x at 640 mosaics, 7-8.5x at
1280.  With rock shadows and sparse rim returns in every mosaic, 1.7x and 0.49 % different.
"""

from __future__ import annotations

from .cache import MaskStore, MosaicMasks, OverlayCache, build_masks, downsample_masks
from .cull import (
    CoverageCuller,
    Placement,
    adds_coverage,
    binarize,
    composite,
    placement_for,
    window,
)
from .index import (
    MapGrid,
    MosaicIndex,
    PlacedMosaic,
    candidate_tiles,
    choose_level,
    mosaic_tile_bounds,
    mosaic_tile_range,
    placed_bounds,
)
from .plan import DEFAULT_GRID, Overlay, PlanStats, overlay_plan, overlay_service, plan_tile

__all__ = [
    "DEFAULT_GRID",
    "CoverageCuller",
    "MapGrid",
    "MaskStore",
    "MosaicIndex",
    "MosaicMasks",
    "Overlay",
    "OverlayCache",
    "PlacedMosaic",
    "Placement",
    "PlanStats",
    "adds_coverage",
    "binarize",
    "build_masks",
    "candidate_tiles",
    "choose_level",
    "composite",
    "downsample_masks",
    "mosaic_tile_bounds",
    "mosaic_tile_range",
    "overlay_plan",
    "overlay_service",
    "placed_bounds",
    "placement_for",
    "plan_tile",
    "window",
]
