"""Navcam stereo point clouds: readers, synthetic clouds, per-location products, batches.

The DEM and overhead-image algorithms themselves are in :mod:`rovermap.dem` (paper section
III.A); this package is their I/O edge.
"""

from __future__ import annotations
