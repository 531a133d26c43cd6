"""Planning a pyramid: build options, how a source maps into the site CRS, levels, disk space.

Pure helpers (:func:`max_zoom_for`, :func:`level_shape`, :func:`same_crs`), the frozen
:class:`PyramidOptions` every build takes, and :func:`_plan`, which decides what to read (the
file itself or a ``WarpedVRT`` into the site CRS) and where it lands in site metres.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyproj
import rasterio
from rasterio.enums import ColorInterp, Resampling
from rasterio.vrt import WarpedVRT

from ..body import SiteFrame
from ..errors import DiskSpaceError, InputError
from ..raster import apply_affine, has_georeferencing, north_up, open_raster, quiet_gdal
from ..types import DemStyle, LayerKind, TileFormat

if TYPE_CHECKING:
    from affine import Affine

__all__ = [
    "FORMATS",
    "GDAL_CACHE_MB",
    "MOSAIC_WEBP_EFFORT",
    "WEBP_EFFORT",
    "PyramidOptions",
    "default_site",
    "level_shape",
    "max_zoom_for",
    "same_crs",
]

FORMATS: dict[str, tuple[str, int | None]] = {
    "webp": ("webp", 80),
    "jpeg": ("jpg", 85),
    "png": ("png", None),
}
"""Tile format -> (file extension, default quality)."""

WEBP_EFFORT = 2
"""libwebp effort (0 fastest .. 6 smallest); libvips' default 4 is ~2x slower for ~5% smaller
tiles, which for the paper's 7.89-gigapixel map is an hour of CPU."""

MOSAIC_WEBP_EFFORT = 0
"""Effort for Navcam mosaic pyramids (:mod:`rovermap.navcam.products`): measured on a demo
3000 x 3000 grey+alpha overhead image, effort 0 takes 0.84-0.91 CPU s against 1.14-1.49 at
effort 2, for 15 % larger tiles (0.30 against 0.26 MB a mosaic): a dense campaign builds
hundreds of small pyramids, and their bytes are few."""

_BYTES_PER_PIXEL = {"webp": 0.5, "jpeg": 0.75, "png": 1.0}  # png: per band
_STRIP_BYTES = 64 * 2**20  # rasterio strip budget (bytes per read)
GDAL_CACHE_MB = 256


@dataclass(frozen=True)
class PyramidOptions:
    """How :func:`rovermap.pyramid.build_pyramid` cuts a source (validated on construction).

    ``tile_size`` pixels (16..8192, default 256); ``fmt`` webp/jpeg/png; ``quality`` 1..100
    (None: 80 WebP, 85 JPEG); ``site`` the frame to place the image in (None: the frame the
    image itself defines, :func:`default_site`); ``pixel_size``/``origin`` place an image by
    hand (metres per pixel, site metres of the top-left corner); ``progress`` shows tqdm bars;
    ``kind="dem"`` renders one band of heights as ``dem_style`` (hillshade or colour) and, with
    ``dem_copy``, keeps the float heights there as a GeoTIFF in the site CRS (``dem_ref`` is
    the name pyramid.json records, default ``dem_copy``'s file name); ``disk_free(path) ->
    bytes`` (default :func:`shutil.disk_usage`) is checked against an estimate first;
    ``on_progress(fraction)`` is called while tiling and an exception it raises aborts the
    build cleanly.  ``build`` is the build id recorded in pyramid.json (:mod:`rovermap.layers`);
    ``overrides`` are fields written over pyramid.json (a mosaic's kind and relative extent);
    ``pending`` is the registration a :data:`rovermap.build.PENDING` marker in the folder
    announces until :func:`rovermap.build.settle` (see :func:`rovermap.build.recover`).

    Examples
    --------
    >>> PyramidOptions(fmt="png", tile_size=32).ext
    'png'
    >>> PyramidOptions(fmt="gif")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    rovermap.errors.InputError: unknown tile format 'gif' (choose webp, jpeg or png)
    """

    tile_size: int = 256
    fmt: TileFormat = "webp"
    quality: int | None = None
    site: SiteFrame | None = None
    pixel_size: float | None = None
    origin: tuple[float, float] | None = None
    progress: bool = True
    kind: LayerKind = "image"
    dem_style: DemStyle = "hillshade"
    dem_copy: Path | None = None
    dem_ref: str | None = None
    disk_free: Callable[[Path], int] | None = field(default=None, compare=False)
    on_progress: Callable[[float], None] | None = field(default=None, compare=False)
    build: str | None = None
    overrides: Mapping[str, Any] | None = field(default=None, compare=False)
    pending: Mapping[str, Any] | None = field(default=None, compare=False)
    effort: int | None = None
    """libwebp effort 0..6 for WebP tiles (None: :data:`WEBP_EFFORT`)."""

    def __post_init__(self) -> None:
        if self.fmt not in FORMATS:
            raise InputError(f"unknown tile format {self.fmt!r} (choose webp, jpeg or png)")
        if not (16 <= int(self.tile_size) <= 8192):
            raise InputError(f"tile size must be between 16 and 8192 pixels, not {self.tile_size}")
        if self.kind not in ("image", "dem"):
            raise InputError(f"unknown layer kind {self.kind!r} (image or dem)")
        if self.dem_style not in ("hillshade", "colour"):
            raise InputError(f"unknown DEM style {self.dem_style!r} (hillshade or colour)")
        if self.quality is not None and not (1 <= self.quality <= 100):
            raise InputError(f"quality must be 1..100, not {self.quality}")
        if self.effort is not None and not (0 <= self.effort <= 6):
            raise InputError(f"WebP effort must be 0..6, not {self.effort}")
        object.__setattr__(self, "tile_size", int(self.tile_size))

    @property
    def ext(self) -> str:
        """The tile file extension."""
        return FORMATS[self.fmt][0]

    @property
    def effective_quality(self) -> int | None:
        """``quality`` or the format's default."""
        return self.quality if self.quality is not None else FORMATS[self.fmt][1]


# -- pure helpers -------------------------------------------------------------------------------
def max_zoom_for(width: int, height: int, tile_size: int) -> int:
    """The full-resolution level Z: the smallest Z with ``tile_size * 2**Z >= max(W, H)``.

    Examples
    --------
    >>> max_zoom_for(256, 100, 256), max_zoom_for(257, 100, 256), max_zoom_for(60763, 129774, 256)
    (0, 1, 9)
    """
    z = 0
    while tile_size * (1 << z) < max(width, height):
        z += 1
    return z


def level_shape(width: int, height: int, max_zoom: int, z: int) -> tuple[int, int]:
    """``(w, h)`` in pixels of level ``z``: ``ceil(W / 2**(Z - z))`` by ``ceil(H / 2**(Z - z))``.

    Examples
    --------
    >>> level_shape(1000, 600, 2, 0), level_shape(1000, 600, 2, 1), level_shape(1000, 600, 2, 2)
    ((250, 150), (500, 300), (1000, 600))
    """
    f = 1 << (max_zoom - z)
    return -(-width // f), -(-height // f)


# -- planning ------------------------------------------------------------------------------------
@dataclass
class _Plan:
    """How a source maps into the site: what to read (the file or a WarpedVRT) and where."""

    ds: Any
    width: int
    height: int
    extent: list[float]
    resolution: float
    georef: str  # "file" or "manual"
    warped: bool
    site: SiteFrame
    colour: list[int] = field(default_factory=list)  # 1-based colour bands
    alpha: int | None = None  # 1-based alpha band

    @property
    def transform(self) -> Affine:
        """Geotransform in the site CRS (projected metres)."""
        e0, n0 = self.site.origin
        return north_up(self.extent[0] + e0, self.extent[3] + n0, self.resolution)


def _bands(ds: Any) -> tuple[list[int], int | None]:
    ci = list(ds.colorinterp)
    alpha = next((i + 1 for i, c in enumerate(ci) if c == ColorInterp.alpha), None)
    colour = [i + 1 for i in range(ds.count) if i + 1 != alpha]
    colour = colour[:3] if len(colour) >= 3 else colour[:1]
    return colour, alpha


def same_crs(a: Any, b: Any, bounds: tuple[float, float, float, float] | None = None) -> bool:
    """True when CRS ``a`` and ``b`` are equal, or differ only by names (the transform between
    them moves the corners and centre of ``bounds`` by less than a micrometre)."""
    ca, cb = pyproj.CRS(a), pyproj.CRS(b)
    if ca.equals(cb, ignore_axis_order=True):
        return True
    if bounds is None or not (ca.is_projected and cb.is_projected):
        return False
    left, bottom, right, top = bounds
    xs = np.array([left, right, left, right, (left + right) / 2])
    ys = np.array([top, top, bottom, bottom, (top + bottom) / 2])
    try:
        t = pyproj.Transformer.from_crs(ca, cb, always_xy=True)
        x2, y2 = t.transform(xs, ys, errcheck=True)
    except pyproj.exceptions.ProjError:
        return False
    return bool(np.all(np.abs(x2 - xs) < 1e-6) and np.all(np.abs(y2 - ys) < 1e-6))


def _site_from_dataset(ds: Any) -> SiteFrame:
    """The site defined by a georeferenced image: reference point at the image centre."""
    crs = pyproj.CRS(ds.crs.to_wkt())
    cx, cy = apply_affine(ds.transform, ds.width / 2.0, ds.height / 2.0)
    if crs.is_projected:
        from ..body import MARS

        lon, lat = pyproj.Transformer.from_crs(crs, MARS.crs, always_xy=True).transform(cx, cy)
        return SiteFrame.from_crs(crs, float(lat), float(lon))
    return SiteFrame.from_reference(float(cy), float(cx))


def default_site(
    path: str | os.PathLike[str], *, pixel_size: float | None = None,
    origin: tuple[float, float] | None = None,
) -> SiteFrame:
    """The site frame a first basemap defines.

    A georeferenced image: its own projected CRS with the reference point at the image centre
    (``SiteFrame.from_crs``), so site metres are projected metres minus the centre; a
    geographic-CRS image gets an equirectangular frame centred on it.  An image placed by hand
    (``pixel_size``/``origin``) or without georeferencing: ``SiteFrame.from_reference(0, 0)``.
    """
    if pixel_size is not None or origin is not None:
        return SiteFrame.from_reference(0.0, 0.0)
    with open_raster(path) as ds:
        if not has_georeferencing(ds):
            return SiteFrame.from_reference(0.0, 0.0)
        return _site_from_dataset(ds)


def _plan(
    ds: Any, src: Path, site: SiteFrame | None, pixel_size: float | None,
    origin: tuple[float, float] | None, stack: contextlib.ExitStack,
) -> _Plan:
    if pixel_size is not None or origin is not None:
        if pixel_size is None or origin is None:
            raise InputError(f"{src}: --pixel-size and --origin go together "
                             f"(got only {'--pixel-size' if origin is None else '--origin'})")
        if not (math.isfinite(pixel_size) and pixel_size > 0):
            raise InputError(f"{src}: --pixel-size must be a positive number of metres, "
                             f"not {pixel_size}")
        x0, y0 = (float(v) for v in origin)
        if not (math.isfinite(x0) and math.isfinite(y0)):
            raise InputError(f"{src}: --origin must be two finite numbers, not {origin}")
        site = site or SiteFrame.from_reference(0.0, 0.0)
        w, h = ds.width, ds.height
        colour, alpha = _bands(ds)
        return _Plan(ds, w, h, [x0, y0 - h * pixel_size, x0 + w * pixel_size, y0],
                     float(pixel_size), "manual", False, site, colour, alpha)
    if not has_georeferencing(ds):
        raise InputError(
            f"{src}: has no georeferencing (no CRS and geotransform); give its pixel size and "
            "the site position of its top-left corner with --pixel-size M --origin X,Y")
    if site is None:
        site = _site_from_dataset(ds)
    t = ds.transform
    square = math.isclose(abs(t.a), abs(t.e), rel_tol=1e-9)
    north_up = t.b == 0 and t.d == 0 and t.a > 0 and t.e < 0
    rd, warped = ds, False
    if not same_crs(ds.crs.to_wkt(), site.crs, ds.bounds) or not north_up or not square:
        kw: dict[str, Any] = {"crs": site.crs_wkt, "resampling": Resampling.bilinear}
        if ds.nodata is None and not any(c == ColorInterp.alpha for c in ds.colorinterp):
            kw["add_alpha"] = True
        try:
            with quiet_gdal():
                rd = stack.enter_context(WarpedVRT(ds, **kw))
                if not math.isclose(rd.res[0], rd.res[1], rel_tol=1e-9):
                    r = min(rd.res)
                    rd.close()
                    rd = stack.enter_context(WarpedVRT(ds, resolution=(r, r), **kw))
        except rasterio.errors.RasterioError as exc:
            raise InputError(f"{src}: cannot reproject it into the site CRS: {exc}") from exc
        warped = True
    left, _, _, top = rd.bounds
    x0, y0 = site.from_projected(left, top)
    res = float(rd.res[0])
    w, h = rd.width, rd.height
    colour, alpha = _bands(rd)
    return _Plan(rd, w, h, [float(x0), float(y0) - h * res, float(x0) + w * res, float(y0)],
                 res, "file", warped, site, colour, alpha)


# -- disk space ------------------------------------------------------------------------------------
def _existing(p: Path) -> Path:
    p = p.absolute()
    while not p.exists() and p.parent != p:
        p = p.parent
    return p


def _disk_free(path: Path) -> int:
    return shutil.disk_usage(_existing(path)).free


def _estimate_bytes(plan: _Plan, fmt: str, tile_size: int, kind: str, direct: bool,
                    keep_dem: bool) -> int:
    """A generous estimate of the bytes a build writes (tiles, temporaries, DEM copy)."""
    w, h = plan.width, plan.height
    zmax = max_zoom_for(w, h, tile_size)
    ntiles = 0
    for z in range(zmax + 1):
        lw, lh = level_shape(w, h, zmax, z)
        ntiles += -(-lw // tile_size) * -(-lh // tile_size)
    nb = (3 if len(plan.colour) >= 3 or kind == "dem" else 1) + 1
    bpp = _BYTES_PER_PIXEL[fmt] * (nb if fmt == "png" else (1.0 if nb > 2 else 0.6))
    tiles = max(w * h * 4 / 3 * bpp, 0) + ntiles * 4096
    temp = 0 if direct else w * h * nb
    dem = w * h * 4 if keep_dem else 0
    return int(1.1 * (tiles + temp + dem)) + 16 * 2**20


def _check_disk(src: Path, where: Path, need: int, free_fn: Callable[[Path], int]) -> None:
    free = int(free_fn(where))
    if need > free:
        raise DiskSpaceError(
            f"{src}: building its pyramid needs about {need / 2**30:.2f} GiB in {where} but only "
            f"{free / 2**30:.2f} GiB is free; nothing was written")


# -- strips ------------------------------------------------------------------------------------
def _strips(width: int, height: int, bytes_per_px: int,
            step: int = 256) -> Iterator[tuple[int, int]]:
    rows = max(16, _STRIP_BYTES // max(1, width * bytes_per_px))
    rows = max(step, rows // step * step) if rows >= step else rows
    for r0 in range(0, height, rows):
        yield r0, min(rows, height - r0)


def _read_error(src: Path, exc: BaseException) -> InputError:
    return InputError(f"{src}: cannot read its pixels (truncated or corrupt file?): {exc}")
