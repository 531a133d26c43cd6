"""Raster reading, rendering and point queries (paper section II: the map and its query tool).

Reading goes through rasterio/GDAL, so GeoTIFF / Cloud-Optimized GeoTIFF, JPEG 2000 (how
HiRISE RDRs are distributed) and PDS3 images (``.IMG`` with an attached label, or a detached
``.LBL``) all open the same way (:func:`open_raster`).  Rendering helpers are pure functions over
numpy arrays: :func:`stretch_to_uint8` (the 8-bit display stretch), :func:`hillshade` (shaded
relief of a DEM) and :func:`colour_ramp` (hypsometric tint).  The query tool of the Map view
(paper section II, "a query tool for displaying detail on a selected point of interest") is
:func:`query_layers`: band values of every image layer and the height of the top DEM at a site
point.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pyproj
import rasterio
import rasterio.errors
import rasterio.windows

from .body import SiteFrame
from .errors import InputError, InputNotFoundError
from .layers import Layer

if TYPE_CHECKING:
    from affine import Affine

    from .project import Project

__all__ = [
    "colour_ramp",
    "hillshade",
    "open_raster",
    "percentile_limits",
    "query_layers",
    "sample_point",
    "stretch_to_uint8",
]

_READ_ERRORS: tuple[type[BaseException], ...] = (rasterio.errors.RasterioError,)


# -- opening ---------------------------------------------------------------------------------
def _label_sibling(path: Path) -> Path | None:
    """The detached PDS3 label next to ``path`` (``X.IMG`` -> ``X.LBL``/``X.lbl``), if any."""
    for suffix in (".LBL", ".lbl", ".Lbl"):
        cand = path.with_suffix(suffix)
        if cand.exists() and cand != path:
            return cand
    return None


@contextmanager
def quiet_gdal() -> Iterator[None]:
    """Silence rasterio's NotGeoreferencedWarning (an image without georeferencing is legal)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
        warnings.simplefilter("ignore", rasterio.errors.RasterioDeprecationWarning)
        yield


def open_raster(path: str | os.PathLike[str]) -> Any:
    """Open a raster for reading, with a clear :class:`InputError` when it is not one.

    A PDS3 ``.IMG`` whose label is detached is opened through its sibling ``.LBL``.
    Raises :class:`InputNotFoundError` for a missing path and :class:`InputError` for a file
    GDAL cannot read (unknown format, truncated header, not an image).
    """
    p = Path(path)
    if not p.exists():
        raise InputNotFoundError(f"{p}: no such file")
    if p.is_dir():
        raise InputError(f"{p}: is a folder, not an image file")
    try:
        with quiet_gdal():
            return rasterio.open(p)
    except _READ_ERRORS as exc:
        label = _label_sibling(p) if p.suffix.lower() == ".img" else None
        if label is not None:
            try:
                with quiet_gdal():
                    return rasterio.open(label)
            except _READ_ERRORS as exc2:
                raise InputError(
                    f"{p}: cannot read it, nor its PDS label {label.name} ({exc2})") from exc2
        raise InputError(
            f"{p}: not an image GDAL can read (unknown format, truncated or corrupt): {exc}"
        ) from exc


def apply_affine(t: Affine, x: float, y: float) -> tuple[float, float]:
    """``t * (x, y)`` for an :class:`affine.Affine` (spelled out: affine 3 deprecates ``*``).

    Examples
    --------
    >>> from affine import Affine
    >>> apply_affine(Affine(0.5, 0.0, 100.0, 0.0, -0.5, 200.0), 2.0, 4.0)
    (101.0, 198.0)
    """
    return t.a * x + t.b * y + t.c, t.d * x + t.e * y + t.f


def north_up(west: float, north: float, res: float) -> Affine:
    """The north-up geotransform with top-left corner (west, north) and square pixels."""
    from affine import Affine

    return Affine(res, 0.0, west, 0.0, -res, north)


def has_georeferencing(ds: Any) -> bool:
    """True when ``ds`` has a CRS and a non-identity geotransform."""
    return ds.crs is not None and not ds.transform.is_identity


# -- stretching --------------------------------------------------------------------------------
def percentile_limits(
    ds: Any, bands: list[int] | None = None, *, low: float = 0.5, high: float = 99.5,
    max_side: int = 2048,
) -> tuple[float, float]:
    """Percentile limits (``low``, ``high``) of the valid pixels of a decimated overview.

    The overview is at most ``max_side`` pixels on its longest side (GDAL uses the file's own
    overviews or JPEG 2000 resolution levels when it has them), so the whole image is never read
    at full resolution.
    """
    bands = bands or list(range(1, ds.count + 1))
    f = max(1.0, max(ds.width, ds.height) / max_side)
    shape = (len(bands), max(1, round(ds.height / f)), max(1, round(ds.width / f)))
    with quiet_gdal():
        a = ds.read(bands, out_shape=shape, masked=True)
    vals = np.ma.compressed(a).astype(np.float64)
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        return 0.0, 1.0
    lo, hi = np.percentile(vals, [low, high])
    if not hi > lo:
        hi = lo + 1.0
    return float(lo), float(hi)


def stretch_to_uint8(a: npt.ArrayLike, lo: float, hi: float) -> npt.NDArray[np.uint8]:
    """Linear stretch of ``a`` to 8 bits: ``round(255 (a - lo) / (hi - lo))`` clipped to 0..255.

    Non-finite values map to 0 (their alpha is set separately).

    Examples
    --------
    >>> stretch_to_uint8([0.0, 50.0, 100.0, 200.0, float("nan")], 0.0, 100.0).tolist()
    [0, 128, 255, 255, 0]
    """
    x = np.asarray(a, dtype=np.float32)
    scale = np.float32(255.0 / (hi - lo)) if hi > lo else np.float32(0.0)
    y: npt.NDArray[np.float32] = (x - np.float32(lo)) * scale
    y = np.nan_to_num(y, nan=0.0, posinf=255.0, neginf=0.0)
    return np.clip(np.rint(y), 0, 255).astype(np.uint8)


# -- DEM rendering -------------------------------------------------------------------------------
def hillshade(
    z: npt.ArrayLike, cell_m: float | tuple[float, float], azimuth: float = 315.0,
    altitude: float = 45.0,
) -> npt.NDArray[np.float64]:
    """Shaded relief of a height grid, in 0..1 (0 = in shadow, 1 = facing the sun).

    The Map view shows DEMs as shaded relief (paper section II).  With Horn's 3x3 gradients
    (``a..i`` the neighbourhood row by row, row 0 north, ``dx``/``dy`` the cell size)::

        dz/dx = ((c + 2f + i) - (a + 2d + g)) / (8 dx)          (east)
        dz/dy = ((a + 2b + c) - (g + 2h + i)) / (8 dy)          (north)
        slope = atan(hypot(dz/dx, dz/dy)),   n = (-dz/dx, -dz/dy, 1) / |.|
        shade = max(0, n . s)

    with ``s`` the unit vector towards the sun (azimuth clockwise from north, altitude above
    the horizon).  Edges repeat the border cells; a NaN height makes itself and its
    neighbours NaN.

    Examples
    --------
    >>> flat = np.zeros((3, 3))
    >>> round(float(hillshade(flat, 1.0)[1, 1]), 4)          # sin(45 deg)
    0.7071
    >>> ramp = np.tile(np.arange(5.0), (5, 1))               # rises to the east
    >>> bool(hillshade(ramp, 1.0)[2, 2] > hillshade(-ramp, 1.0)[2, 2])  # sun in the north-west
    True
    >>> ramp_n = np.tile(np.arange(5.0)[::-1, None], (1, 5))   # rises to the north
    >>> bool(hillshade(ramp_n, 1.0)[2, 2] < hillshade(-ramp_n, 1.0)[2, 2])
    True
    """
    a = np.asarray(z, dtype=np.float64)
    if a.ndim != 2:
        raise InputError(f"hillshade needs a 2-D height grid, got shape {a.shape}")
    if isinstance(cell_m, tuple):
        dx, dy = float(cell_m[0]), float(cell_m[1])
    else:
        dx = dy = float(cell_m)
    p = np.pad(a, 1, mode="edge")
    tl, tc, tr = p[:-2, :-2], p[:-2, 1:-1], p[:-2, 2:]
    ml, mr = p[1:-1, :-2], p[1:-1, 2:]
    bl, bc, br = p[2:, :-2], p[2:, 1:-1], p[2:, 2:]
    gx = ((tr + 2 * mr + br) - (tl + 2 * ml + bl)) / (8.0 * dx)
    gy = ((tl + 2 * tc + tr) - (bl + 2 * bc + br)) / (8.0 * dy)
    az = math.radians(azimuth)
    alt = math.radians(altitude)
    sx, sy, sz = math.sin(az) * math.cos(alt), math.cos(az) * math.cos(alt), math.sin(alt)
    norm = np.sqrt(gx * gx + gy * gy + 1.0)
    shade = (-gx * sx - gy * sy + sz) / norm
    shade[np.isnan(a)] = np.nan
    return np.clip(shade, 0.0, 1.0)


_RAMP = np.array([
    [0.00, 40, 30, 120],
    [0.20, 30, 110, 200],
    [0.40, 60, 180, 120],
    [0.60, 230, 220, 90],
    [0.80, 200, 110, 50],
    [1.00, 250, 245, 240],
])


def colour_ramp(z: npt.ArrayLike, zmin: float, zmax: float) -> npt.NDArray[np.uint8]:
    """Hypsometric tint: heights ``zmin..zmax`` -> RGB (deep blue, cyan-green, yellow, brown,
    white), piecewise linear in ``t = (z - zmin) / (zmax - zmin)`` clipped to 0..1.

    Examples
    --------
    >>> colour_ramp([0.0, 100.0], 0.0, 100.0).tolist()
    [[40, 30, 120], [250, 245, 240]]
    >>> colour_ramp(np.zeros((2, 3)), 0.0, 1.0).shape
    (2, 3, 3)
    """
    a = np.asarray(z, dtype=np.float64)
    span = zmax - zmin if zmax > zmin else 1.0
    t = np.clip(np.nan_to_num((a - zmin) / span, nan=0.0), 0.0, 1.0)
    out = np.empty((*a.shape, 3), dtype=np.uint8)
    for c in range(3):
        out[..., c] = np.rint(np.interp(t, _RAMP[:, 0], _RAMP[:, c + 1])).astype(np.uint8)
    return out


# -- point queries -----------------------------------------------------------------------------
@lru_cache(maxsize=64)
def _transformer(src_wkt: str, dst_wkt: str) -> pyproj.Transformer:
    return pyproj.Transformer.from_crs(
        pyproj.CRS(src_wkt), pyproj.CRS(dst_wkt), always_xy=True)


def _read_pixel(ds: Any, row: int, col: int) -> list[float] | None:
    if not (0 <= row < ds.height and 0 <= col < ds.width):
        return None
    win = rasterio.windows.Window(col, row, 1, 1)
    with quiet_gdal():
        vals = ds.read(window=win, masked=True)[:, 0, 0]
        mask = ds.dataset_mask(window=win)[0, 0]
    if mask == 0 or (np.ma.is_masked(vals) and np.ma.getmaskarray(vals).all()):
        return None
    out = [float(v) for v in np.ma.filled(vals.astype(np.float64), np.nan)]
    if all(math.isnan(v) for v in out):
        return None
    return out


def sample_point(
    path: str | os.PathLike[str], x_site: float, y_site: float, site: SiteFrame
) -> list[float] | None:
    """Band values of the raster at ``path`` at the site point (x, y), or None.

    None when the point is outside the raster, on a nodata / masked pixel, or the raster has
    no georeferencing.  The raster may be in any CRS; the point is transformed into it.
    """
    with open_raster(path) as ds:
        if not has_georeferencing(ds):
            return None
        e, n = site.to_projected(x_site, y_site)
        ds_wkt = ds.crs.to_wkt()
        if not pyproj.CRS(ds_wkt).equals(site.crs, ignore_axis_order=True):
            e, n = _transformer(site.crs_wkt, ds_wkt).transform(float(e), float(n))
        col, row = apply_affine(~ds.transform, float(e), float(n))
        if not (math.isfinite(col) and math.isfinite(row)):
            return None
        return _read_pixel(ds, math.floor(row), math.floor(col))


def _sample_manual(path: str, info: dict[str, Any], x: float, y: float) -> list[float] | None:
    """A source placed with --pixel-size/--origin: its pixel grid is the pyramid's."""
    xmin, _, _, ymax = info["extent"]
    res = float(info["resolution"])
    col, row = math.floor((x - xmin) / res), math.floor((ymax - y) / res)
    with open_raster(path) as ds:
        return _read_pixel(ds, row, col)


def _sample_tile(folder: Path, info: dict[str, Any], x: float, y: float) -> list[float] | None:
    """The value of the full-resolution tile's pixel at (x, y) (alpha dropped); None where
    there is none, also for a layer whose pyramid is not built (its info has no grid)."""
    if not all(k in info for k in ("extent", "resolution", "width", "height", "tile_size",
                                   "path", "max_zoom")):
        return None
    xmin, _, _, ymax = info["extent"]
    res = float(info["resolution"])
    col, row = math.floor((x - xmin) / res), math.floor((ymax - y) / res)
    if not (0 <= col < info["width"] and 0 <= row < info["height"]):
        return None
    ts = int(info["tile_size"])
    tile = folder / info["path"].format(z=info["max_zoom"], x=col // ts, y=row // ts)
    if not tile.exists():
        return None
    from PIL import Image

    with Image.open(tile) as im:
        px = im.getpixel((col % ts, row % ts))
        mode = im.mode
    if px is None:
        return None
    vals = [float(v) for v in (px if isinstance(px, tuple) else (px,))]
    if mode in ("RGBA", "LA"):
        if vals[-1] == 0:
            return None
        vals = vals[:-1]
    return vals


def query_layers(project: Project, x: float, y: float) -> dict[str, Any]:
    """What the query tool shows at site point (x, y).

    ``pixels``: for each image layer (bottom first) that covers the point, its band values,
    read from the original source file when it still exists, else from the full-resolution
    tile.  ``elevation``: the height from the top-most DEM layer's kept float DEM that has a
    value there, or None.
    """
    site = project.site
    pixels: list[dict[str, Any]] = []
    elevation: dict[str, Any] | None = None
    layers = project.layers()
    for lay in layers:
        if lay["kind"] != "image":
            continue
        info = lay["info"]
        src = lay.get("source")
        value: list[float] | None
        try:
            if src and Path(src).exists():
                if info.get("georef") == "manual" or site is None:
                    value = _sample_manual(src, info, x, y)
                else:
                    value = sample_point(src, x, y, site)
            else:
                value = _sample_tile(Layer.from_row(lay).folder(project.tiles_dir), info, x, y)
        except InputError:
            value = _sample_tile(Layer.from_row(lay).folder(project.tiles_dir), info, x, y)
        if value is not None:
            pixels.append({"layer": lay["id"], "name": lay["name"], "value": value})
    if site is not None:
        for lay in reversed(layers):
            dem = lay["info"].get("dem") if lay["kind"] == "dem" else None
            if not dem or not dem.get("file"):
                continue
            f = project.root / dem["file"]
            if not f.exists():
                continue
            v = sample_point(f, x, y, site)
            if v is not None:
                elevation = {"layer": lay["id"], "name": lay["name"], "value": v[0]}
                break
    return {"pixels": pixels, "elevation": elevation}
