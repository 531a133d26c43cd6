"""The Navcam DEM height under a map point, for the query tool (paper section III.A).

A location's DEM grid is relative to the location (north-west corner at (-15, +15) m from it,
2 cm cells, a cell contains its north-west corner), so it follows the location's *current*
position: the point (x, y) falls in column ``floor((x - px + 15) / cell)`` and row
``floor((15 - (y - py)) / cell)`` of the DEM of the location drawn at (px, py).  Where several
DEMs cover the point, the one drawn on top (highest draw order) with data there answers.

A correction may carry a heading (issue 13): the location's DEM is then drawn rotated about the
location by ``phi`` degrees clockwise (:func:`rovermap.localize.run.mosaic_rotations`), so the
map offset ``q = (dx, dy)`` reads the DEM at ``R(-phi) q``, ``R(phi) (x, y) = (x cos phi +
y sin phi, -x sin phi + y cos phi)`` (:func:`unrotate`).
"""

from __future__ import annotations

import math
import sqlite3
from collections import OrderedDict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import rasterio

from .products import DEM_CELL_M, DEM_NODATA, SIZE_M

if TYPE_CHECKING:
    from ..project import Project

_CACHE: OrderedDict[str, np.ndarray] = OrderedDict()
_CACHE_SIZE = 8


def _dem(path: Path) -> np.ndarray:
    key = str(path)
    hit = _CACHE.get(key)
    if hit is None:
        with rasterio.open(path) as ds:
            hit = ds.read(1)
        hit = np.where(hit == DEM_NODATA, np.nan, hit)
        _CACHE[key] = hit
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    else:
        _CACHE.move_to_end(key)
    return hit


def cell_of(dx: float, dy: float, shape: tuple[int, int],
            cell_m: float = DEM_CELL_M, size_m: float = SIZE_M) -> tuple[int, int] | None:
    """(row, col) of the DEM cell at offset (dx, dy) from the location, or None outside.

    Examples
    --------
    >>> cell_of(-15.0, 15.0, (1500, 1500))
    (0, 0)
    >>> cell_of(0.0, 0.0, (1500, 1500))
    (750, 750)
    >>> cell_of(15.0, 0.0, (1500, 1500)) is None
    True
    """
    col = math.floor((dx + size_m / 2) / cell_m)
    row = math.floor((size_m / 2 - dy) / cell_m)
    if 0 <= row < shape[0] and 0 <= col < shape[1]:
        return row, col
    return None


def unrotate(dx: float, dy: float, phi_deg: float) -> tuple[float, float]:
    """The DEM offset ``R(-phi) q`` shown at map offset ``q = (dx, dy)`` of a location whose
    mosaic is drawn rotated ``phi_deg`` clockwise.

    Examples
    --------
    >>> [round(v, 6) for v in unrotate(1.0, 0.0, 90.0)]   # east on the map was north
    [0.0, 1.0]
    """
    a = math.radians(phi_deg)
    c, s = math.cos(a), math.sin(a)
    return dx * c - dy * s, dx * s + dy * c


def _rotations(project: Project) -> dict[int, float]:
    try:
        from ..localize.run import mosaic_rotations
    except ImportError:  # pragma: no cover
        return {}
    try:
        return mosaic_rotations(project)
    except sqlite3.Error:  # a database without headings: nothing is rotated
        return {}


def query_height(project: Project, positions: np.ndarray, x: float, y: float,
                 z: np.ndarray | None = None,
                 rotations: dict[int, float] | None = None) -> dict[str, Any] | None:
    """``{point, height, elevation}`` of the top-most Navcam DEM with data at (x, y), or None.

    ``height`` is metres above the rover's origin; ``elevation`` adds the location's
    reported z when the traverse has one (``z``: the traverse's z column; read from the
    project when not given).  ``rotations``: degrees clockwise per location whose correction
    carries a heading (read from the project when not given).
    """
    trav_z = z
    rot = rotations
    for m in sorted(project.mosaics(), key=lambda m: -m["draw_order"]):
        p = int(m["point"])
        if p >= len(positions):
            continue
        dx, dy = x - positions[p, 0], y - positions[p, 1]
        if math.hypot(dx, dy) > SIZE_M / 2 * math.sqrt(2):
            continue
        if rot is None:
            rot = _rotations(project)
        if rot.get(p):
            dx, dy = unrotate(dx, dy, rot[p])
        if abs(dx) > SIZE_M / 2 or abs(dy) > SIZE_M / 2:
            continue
        path = Path(m["dem_path"])
        if not path.is_absolute():
            path = project.root / path
        if not path.exists():
            continue
        dem = _dem(path)
        rc = cell_of(dx, dy, dem.shape)
        if rc is None or not np.isfinite(dem[rc]):
            continue
        h = float(dem[rc])
        if trav_z is None:
            t = project.traverse()
            trav_z = t.z if t is not None else np.array([])
        z0 = float(trav_z[p]) if p < len(trav_z) and np.isfinite(trav_z[p]) else None
        return {"point": p, "height": h, "elevation": None if z0 is None else z0 + h}
    return None
