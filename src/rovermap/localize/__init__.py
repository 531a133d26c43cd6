"""Automatic localization: register each Navcam mosaic to the orbital basemap (issue 13).

:mod:`.register` holds the algorithm (pure numpy/SciPy); :mod:`.run` reads a project's mosaics
and basemap, runs it per location and stores the proposals.
"""

from __future__ import annotations

from .register import ACCEPT, Registration, Window, register

__all__ = ["ACCEPT", "Registration", "Window", "register"]
