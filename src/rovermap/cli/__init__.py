"""The ``rovermap`` command line: one module per command, shared options in :mod:`.options`."""

from __future__ import annotations

# Each command module registers its commands on ``main`` when imported.
from . import basemap, dem, demo, deploy, export, history, navcam, places, serve, traverse
from .options import main

__all__ = ["basemap", "dem", "demo", "deploy", "export", "history", "main", "navcam", "places",
           "serve", "traverse"]
