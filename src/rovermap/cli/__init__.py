"""The ``rovermap`` command line: one module per command, shared options in :mod:`.options`."""

from __future__ import annotations

# Each command module registers its commands on ``main`` when imported.
from . import (
    basemap,
    check,
    db,
    dem,
    demo,
    deploy,
    export,
    history,
    localize,
    navcam,
    places,
    serve,
    traverse,
    users,
)
from .options import main

__all__ = [
    "basemap",
    "check",
    "db",
    "dem",
    "demo",
    "deploy",
    "export",
    "history",
    "localize",
    "main",
    "navcam",
    "places",
    "serve",
    "traverse",
    "users",
]
