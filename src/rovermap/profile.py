"""Elevation profiles along a line: DEM layers and Navcam DEMs, ground metres on the sphere.

A profile samples a polyline of site points at ``n`` points equally spaced along it, and gives
for each sample its ground distance from the start and the height of the DEM there, with the
slope along the line.

Maths.  Samples are spaced evenly in site metres along the polyline (the site frame is an
equirectangular projection, locally a uniform scaling of the ground, so even in site metres
is even on the ground along each segment).  Distances are geodesics on the body's sphere
(pyproj ``Geod`` with the Mars radius of :mod:`rovermap.body`, through
:meth:`SiteFrame.ground_distance`), summed sample to sample: true at any latitude, where
site metres are not.  Heights are bilinear in the DEM's pixel grid (NaN when any of the four
pixels is nodata or outside).  The slope at sample i is ``atan(dz/ds)`` in degrees with
``dz/ds`` the second-order central difference over the uneven ground distances
(``numpy.gradient``; one-sided at the ends): the directional slope along the line, positive
uphill from the start, not the terrain's steepest slope.  Paper section III.A (Navcam DEMs
for traversability) and II (orbital DEM layers).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pyproj
import rasterio
from scipy.ndimage import map_coordinates

from .body import SiteFrame
from .errors import InputError
from .types import FloatArray

if TYPE_CHECKING:
    from .project import Project

MAX_SAMPLES = 4096


def sample_polyline(xy: npt.ArrayLike, n: int) -> FloatArray:
    """``n`` points evenly spaced along the polyline ``xy`` (k, 2), ends included.

    Examples
    --------
    >>> sample_polyline([[0, 0], [10, 0], [10, 10]], 5).tolist()
    [[0.0, 0.0], [5.0, 0.0], [10.0, 0.0], [10.0, 5.0], [10.0, 10.0]]
    """
    a = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(a) < 2:
        raise InputError("a profile needs a line of at least two points")
    if not 2 <= n <= MAX_SAMPLES:
        raise InputError(f"a profile has 2 to {MAX_SAMPLES} samples, not {n}")
    seg = np.hypot(*np.diff(a, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= 0:
        raise InputError("the profile line has zero length")
    t = np.linspace(0.0, cum[-1], n)
    return np.column_stack([np.interp(t, cum, a[:, 0]), np.interp(t, cum, a[:, 1])])


def ground_distances(frame: SiteFrame, pts: npt.ArrayLike) -> FloatArray:
    """Cumulative ground distance (m, on the body's sphere) along the site points ``pts``.

    Examples
    --------
    >>> f = SiteFrame.from_reference(0.0, 0.0)
    >>> [round(float(d), 3) for d in ground_distances(f, [[0, 0], [100, 0], [100, 100]])]
    [0.0, 100.0, 200.0]
    """
    p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    d = frame.ground_distance(p[:-1, 0], p[:-1, 1], p[1:, 0], p[1:, 1])
    return np.concatenate([[0.0], np.cumsum(d)])


def slope_deg(distance: npt.ArrayLike, z: npt.ArrayLike) -> FloatArray:
    """Slope along the line in degrees (positive uphill), NaN where a height is missing.

    Examples
    --------
    >>> slope_deg([0, 1, 2, 3], [0, 1, 2, 2]).round(1).tolist()
    [45.0, 45.0, 26.6, 0.0]
    >>> slope_deg([0, 1, 2], [0, np.nan, 2]).tolist()
    [nan, nan, nan]
    """
    s = np.asarray(distance, dtype=np.float64)
    h = np.asarray(z, dtype=np.float64)
    if len(s) < 2:
        return np.full(len(s), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.gradient(h, s)
    g = np.where(np.isfinite(h), g, np.nan)
    return np.asarray(np.degrees(np.arctan(g)), dtype=np.float64)


def bilinear(grid: npt.ArrayLike, rows: npt.ArrayLike, cols: npt.ArrayLike) -> FloatArray:
    """Bilinear values of ``grid`` at fractional pixel-centre coordinates (NaN outside/nodata).

    Coordinates are in pixel-centre units: (0, 0) is the centre of the top-left pixel.

    Examples
    --------
    >>> bilinear([[0.0, 2.0], [4.0, 6.0]], [0.5, 0.0, 3.0], [0.5, 0.0, 0.0]).tolist()
    [3.0, 0.0, nan]
    """
    g = np.asarray(grid, dtype=np.float64)
    r = np.asarray(rows, dtype=np.float64)
    c = np.asarray(cols, dtype=np.float64)
    inside = (r >= 0) & (c >= 0) & (r <= g.shape[0] - 1) & (c <= g.shape[1] - 1)
    v = map_coordinates(g, [np.clip(r, 0, g.shape[0] - 1), np.clip(c, 0, g.shape[1] - 1)],
                        order=1, mode="nearest", prefilter=False)
    return np.where(inside, v, np.nan)


def dem_heights(path: Path, frame: SiteFrame, pts: npt.ArrayLike) -> FloatArray:
    """Bilinear heights of the DEM file ``path`` (any CRS) at the site points ``pts``."""
    p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    e, n = frame.to_projected(p[:, 0], p[:, 1])
    with rasterio.open(path) as ds:
        if ds.crs is not None and not pyproj.CRS(ds.crs.to_wkt()).equals(frame.crs):
            t = pyproj.Transformer.from_crs(frame.crs, pyproj.CRS(ds.crs.to_wkt()),
                                            always_xy=True)
            e, n = t.transform(e, n)
        inv = ~ds.transform
        col, row = inv * (np.asarray(e), np.asarray(n))
        col, row = np.asarray(col) - 0.5, np.asarray(row) - 0.5
        out = np.full(len(p), np.nan)
        ok = np.isfinite(col) & np.isfinite(row)
        if not ok.any():
            return out
        c0 = max(0, int(np.floor(col[ok].min())) - 1)
        r0 = max(0, int(np.floor(row[ok].min())) - 1)
        c1 = min(ds.width, int(np.ceil(col[ok].max())) + 2)
        r1 = min(ds.height, int(np.ceil(row[ok].max())) + 2)
        if c1 <= c0 or r1 <= r0:
            return out
        win = rasterio.windows.Window(c0, r0, c1 - c0, r1 - r0)
        data = ds.read(1, window=win, masked=True).astype(np.float64).filled(np.nan)
    return bilinear(data, row - r0, col - c0)


def summary(z: npt.ArrayLike) -> dict[str, float | None]:
    """min, max, total climb and descent (m) of a height series (NaN gaps skipped).

    Examples
    --------
    >>> summary([1.0, 3.0, np.nan, 2.0, 5.0])
    {'min': 1.0, 'max': 5.0, 'gain_m': 5.0, 'loss_m': 1.0}
    >>> summary([np.nan])
    {'min': None, 'max': None, 'gain_m': None, 'loss_m': None}
    """
    a = np.asarray(z, dtype=np.float64)
    v = a[np.isfinite(a)]
    if v.size == 0:
        return {"min": None, "max": None, "gain_m": None, "loss_m": None}
    d = np.diff(v)
    return {"min": float(v.min()), "max": float(v.max()), "gain_m": float(d[d > 0].sum()),
            "loss_m": float(-d[d < 0].sum())}


def nan_to_none(a: npt.ArrayLike, digits: int = 4) -> list[float | None]:
    """A JSON-ready list: NaN -> None, rounded.

    Examples
    --------
    >>> nan_to_none([1.23456, np.nan], 2)
    [1.23, None]
    """
    return [None if not np.isfinite(v) else round(float(v), digits)
            for v in np.asarray(a, dtype=np.float64)]


def navcam_heights(project: Project, positions: npt.ArrayLike, pts: npt.ArrayLike
                   ) -> tuple[FloatArray, FloatArray, npt.NDArray[np.int64]]:
    """Heights of the top-most Navcam DEM with data at each site point.

    Returns (height above the location's rover origin, elevation = the location's traverse
    z + height or NaN when the traverse has no z, location index or -1).  Each DEM is placed
    at its location's position in ``positions`` (the corrected path), as the map draws it.
    """
    from .navcam.products import DEM_CELL_M, SIZE_M
    from .navcam.query import _dem

    p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    height = np.full(len(p), np.nan)
    point = np.full(len(p), -1, dtype=np.int64)
    root = Path(project.root)
    for m in sorted(project.mosaics(), key=lambda m: -int(m["draw_order"])):
        k = int(m["point"])
        if k >= len(pos):
            continue
        todo = np.isnan(height)
        dx, dy = p[:, 0] - pos[k, 0], p[:, 1] - pos[k, 1]
        near = todo & (np.abs(dx) <= SIZE_M / 2) & (np.abs(dy) <= SIZE_M / 2)
        if not near.any():
            continue
        f = Path(m["dem_path"])
        f = f if f.is_absolute() else root / f
        if not f.exists():
            continue
        dem = _dem(f)
        cell = SIZE_M / dem.shape[0] if dem.shape[0] else DEM_CELL_M
        rows = (SIZE_M / 2 - dy[near]) / cell - 0.5
        cols = (dx[near] + SIZE_M / 2) / cell - 0.5
        h = bilinear(dem, rows, cols)
        idx = np.flatnonzero(near)[np.isfinite(h)]
        height[idx] = h[np.isfinite(h)]
        point[idx] = k
    elevation = np.full(len(p), np.nan)
    trav = project.traverse()
    tz = getattr(trav, "z", None) if trav is not None else None
    if tz is not None:
        z = np.asarray(tz, dtype=np.float64)
        have = point >= 0
        zz = np.where(point[have] < len(z), z[np.minimum(point[have], len(z) - 1)], np.nan)
        elevation[have] = zz + height[have]
    return height, elevation, point
