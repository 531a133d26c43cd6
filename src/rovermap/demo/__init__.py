"""The demo site: a synthetic but realistic Mars site built from a seed.

:mod:`.terrain` is the ground truth surface, :mod:`.traverse` the rover's true and reported
paths, :mod:`.site` builds a project folder from them (``rovermap demo``).
"""

from __future__ import annotations

from .site import build_demo, build_navcam, traverse_stats, truth
from .terrain import Terrain
from .traverse import DemoTraverse, drive_errors, generate_traverse

__all__ = ["DemoTraverse", "Terrain", "build_demo", "build_navcam", "drive_errors",
           "generate_traverse", "traverse_stats", "truth"]
