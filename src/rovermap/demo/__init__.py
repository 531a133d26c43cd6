"""The demo site: a synthetic but realistic Mars site built from a seed.

:mod:`.terrain` is the ground truth surface, :mod:`.traverse` the rover's true and reported
paths, :mod:`.site` builds a project folder from them (``rovermap demo``).
"""

from __future__ import annotations

from .terrain import Terrain

__all__ = ["Terrain"]
