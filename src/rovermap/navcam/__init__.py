"""Navcam stereo point clouds: readers, synthetic clouds, per-location products, batches.

The DEM and overhead-image algorithms themselves are in :mod:`rovermap.dem` (paper section
III.A); this package is their I/O edge.
"""

from __future__ import annotations

from .batch import BatchResult, run_batch
from .products import build_location, location_position
from .readers import read_cloud
from .synth import hemisphere_rocks, synthesize_cloud

__all__ = [
    "BatchResult",
    "build_location",
    "hemisphere_rocks",
    "location_position",
    "read_cloud",
    "run_batch",
    "synthesize_cloud",
]
