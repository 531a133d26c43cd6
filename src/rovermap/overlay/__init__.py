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
4. :mod:`.plan` -- :func:`plan_tile` (pure) and :func:`overlay_plan` (the server's entry).

Where it runs: on the server.  See the measured reasons at the end of this docstring.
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
