"""The ``rovermap`` command line: one module per command, shared options in :mod:`.options`."""

from __future__ import annotations

import click

from .options import main

# Each command module registers its commands on ``main`` when imported.
from . import basemap, demo, deploy, dem, export, history, navcam, places, serve, traverse  # noqa: E402,F401,I001

__all__ = ["main"]
