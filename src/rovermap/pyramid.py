"""Basemap tile pyramids (paper section II, Maestro Map View).

"We begin by sectioning the full resolution map image in advance into tiles of equal size.
We then scale the image down by two and repeat the tiling. We continue iterations of scaling
and tiling until the reduced map image fits within a single tile."  The Map view then fetches
only the tiles of the right level for the current scale and view.

:func:`build_pyramid` cuts one orbital image (GeoTIFF / COG, JPEG 2000, PDS3) into that
pyramid, in the layout of ``docs/api.md``::

    DEST/pyramid.json              written last: the folder is complete exactly when it exists
    DEST/{z}/{x}/{y}.<ext>         z = 0 coarsest (whole image in one tile), z = max_zoom full res

With ``Z = max_zoom`` the smallest integer such that ``tile_size * 2**Z >= max(W, H)``, level
``z`` is the image shrunk by ``2**(Z - z)`` (2x2 box means per halving), ``ceil(W / 2**(Z-z))``
by ``ceil(H / 2**(Z-z))`` pixels, cut from its top-left corner into ``tile_size`` squares;
edge tiles are padded (transparent for WebP/PNG, black for JPEG), tiles wholly outside the
image are not written.

Memory stays bounded for any image size (the paper's map is 60763 x 129774 pixels): libvips
streams the image through ``dzsave`` in strips, and inputs libvips cannot read itself (JPEG
2000, PDS, 16-bit/float needing a stretch, images to reproject, DEMs to shade) are first
streamed by rasterio in row strips into a temporary 8-bit tiled TIFF next to the output.
dzsave's ``google`` layout writes ``z/y/x``; the tiles are renamed to ``z/x/y`` afterwards
(renames only, no re-encoding).  Everything is built in a temporary sibling folder that is
renamed into place at the end, and removed on error or Ctrl-C.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shutil
import signal
import threading
import unicodedata
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyproj
import pyvips
import rasterio
import rasterio.windows
from rasterio.enums import ColorInterp, Resampling
from rasterio.vrt import WarpedVRT
from tqdm import tqdm

from .body import SiteFrame
from .errors import DiskSpaceError, InputError, NotFoundError, RovermapError
from .raster import (
    apply_affine,
    colour_ramp,
    has_georeferencing,
    hillshade,
    north_up,
    open_raster,
    percentile_limits,
    quiet_gdal,
    stretch_to_uint8,
)

if TYPE_CHECKING:
    from .project import Project

__all__ = [
    "FORMATS",
    "add_image_layer",
    "build_pyramid",
    "default_site",
    "level_shape",
    "max_zoom_for",
    "remove_layer",
    "slugify",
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

_BYTES_PER_PIXEL = {"webp": 0.5, "jpeg": 0.75, "png": 1.0}  # png: per band
_STRIP_BYTES = 64 * 2**20  # rasterio strip budget (bytes per read)
DEM_NODATA = -32767.0
GDAL_CACHE_MB = 256
DemStyleName = str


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


def slugify(name: str) -> str:
    """A layer id from a name: lower-case ASCII letters, digits and single dashes.

    Examples
    --------
    >>> slugify("HiRISE ESP_012345_1755 (red)"), slugify("   "), slugify("Gale DEM.tif")
    ('hirise-esp_012345_1755-red', 'layer', 'gale-dem-tif')
    """
    s = unicodedata.normalize("NFKD", name).encode("ascii", "ignore").decode().lower()
    s = re.sub(r"[^a-z0-9_]+", "-", s).strip("-")
    return s[:60] or "layer"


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
    def transform(self) -> Any:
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
        from .body import MARS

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


# -- temporary folders, interrupts ------------------------------------------------------------
def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _clean_stale(dest: Path) -> None:
    """Remove temporaries of ``dest`` left by builds whose process no longer runs (kill -9)."""
    if not dest.parent.exists():
        return
    pat = re.compile(rf"^\.{re.escape(dest.name)}\.(?:tmp|old)-(\d+)-")
    for entry in dest.parent.iterdir():
        m = pat.match(entry.name)
        if m and int(m.group(1)) != os.getpid() and not _pid_alive(int(m.group(1))):
            shutil.rmtree(entry, ignore_errors=True)


def _tmp_sibling(p: Path, tag: str = "tmp") -> Path:
    return p.parent / f".{p.name}.{tag}-{os.getpid()}-{os.urandom(4).hex()}"


class _Guard:
    """Turns Ctrl-C during a libvips evaluation into a clean kill of that evaluation.

    While libvips runs, Python's default SIGINT handler cannot raise; this handler sets a flag
    that the ``eval`` progress callback sees, and the callback kills the pipeline.
    """

    def __init__(self) -> None:
        self.interrupted = False
        self.error: BaseException | None = None
        self._old: Any = None

    def __enter__(self) -> _Guard:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum: int, frame: Any) -> None:
        self.interrupted = True

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)

    def reraise(self) -> None:
        if self.error is not None:
            raise self.error
        if self.interrupted:
            raise KeyboardInterrupt


# -- streaming through GDAL ------------------------------------------------------------
def _strips(width: int, height: int, bytes_per_px: int,
            step: int = 256) -> Iterator[tuple[int, int]]:
    rows = max(16, _STRIP_BYTES // max(1, width * bytes_per_px))
    rows = max(step, rows // step * step) if rows >= step else rows
    for r0 in range(0, height, rows):
        yield r0, min(rows, height - r0)


def _read_error(src: Path, exc: BaseException) -> InputError:
    return InputError(f"{src}: cannot read its pixels (truncated or corrupt file?): {exc}")


def _stream_to_tiff(plan: _Plan, src: Path, out: Path, progress: bool) -> dict[str, Any]:
    """Write the source as an 8-bit tiled TIFF (colour bands + alpha) in strips."""
    ds = plan.ds
    dtype = np.dtype(ds.dtypes[plan.colour[0] - 1])
    stretch = None
    if dtype != np.uint8:
        try:
            stretch = percentile_limits(ds, plan.colour)
        except rasterio.errors.RasterioError as exc:
            raise _read_error(src, exc) from exc
    nb = len(plan.colour) + 1
    profile = {
        "driver": "GTiff", "width": plan.width, "height": plan.height, "count": nb,
        "dtype": "uint8", "tiled": True, "blockxsize": 256, "blockysize": 256,
        "interleave": "pixel", "BIGTIFF": "IF_SAFER", "photometric":
        "RGB" if nb == 4 else "MINISBLACK", "alpha": "UNASSOCIATED",
    }
    bar = tqdm(total=plan.height, unit="row", desc=f"reading {src.name}", disable=not progress,
               leave=False)
    try:
        with quiet_gdal(), rasterio.open(out, "w", **profile) as dst:
            for r0, nr in _strips(plan.width, plan.height, nb * dtype.itemsize):
                win = rasterio.windows.Window(0, r0, plan.width, nr)
                try:
                    a = ds.read(plan.colour, window=win)
                    m = ds.dataset_mask(window=win)
                except rasterio.errors.RasterioError as exc:
                    raise _read_error(src, exc) from exc
                if stretch is not None:
                    valid = m > 0
                    if a.dtype.kind == "f":
                        valid &= np.isfinite(a).all(axis=0)
                        m = np.where(valid, m, 0).astype(np.uint8)
                    a = stretch_to_uint8(a, *stretch)
                dst.write(a, list(range(1, nb)), window=win)
                dst.write(m, nb, window=win)
                bar.update(nr)
    finally:
        bar.close()
    return {"stretch": list(stretch)} if stretch is not None else {}


def _copy_dem(plan: _Plan, src: Path, out: Path, progress: bool) -> tuple[float, float]:
    """Copy band 1 of a DEM as float32 GeoTIFF in the site CRS; return its (min, max)."""
    ds = plan.ds
    band = plan.colour[0]
    profile = {
        "driver": "GTiff", "width": plan.width, "height": plan.height, "count": 1,
        "dtype": "float32", "nodata": DEM_NODATA, "crs": plan.site.crs_wkt,
        "transform": plan.transform, "tiled": True, "blockxsize": 256, "blockysize": 256,
        "compress": "deflate", "predictor": 3, "zlevel": 1, "BIGTIFF": "IF_SAFER",
    }
    zmin, zmax = math.inf, -math.inf
    bar = tqdm(total=plan.height, unit="row", desc=f"copying DEM {src.name}",
               disable=not progress, leave=False)
    try:
        with quiet_gdal(), rasterio.open(out, "w", **profile) as dst:
            for r0, nr in _strips(plan.width, plan.height, 8):
                win = rasterio.windows.Window(0, r0, plan.width, nr)
                try:
                    a = ds.read(band, window=win).astype(np.float32)
                    m = ds.dataset_mask(window=win)
                except rasterio.errors.RasterioError as exc:
                    raise _read_error(src, exc) from exc
                valid = (m > 0) & np.isfinite(a)
                if ds.nodata is not None:
                    valid &= a != np.float32(ds.nodata)
                if valid.any():
                    zmin = min(zmin, float(a[valid].min()))
                    zmax = max(zmax, float(a[valid].max()))
                dst.write(np.where(valid, a, np.float32(DEM_NODATA)), 1, window=win)
                bar.update(nr)
    finally:
        bar.close()
    if not math.isfinite(zmin):
        raise InputError(f"{src}: the DEM has no valid heights (all nodata)")
    return zmin, zmax


def _fill_ring(z: np.ndarray) -> np.ndarray:
    """Give NaN cells next to valid ones the mean of their valid 3x3 neighbours."""
    nan = np.isnan(z)
    if not nan.any():
        return z
    from scipy import ndimage  # lazy: scipy takes a second to import

    v = np.where(nan, 0.0, z)
    s = ndimage.uniform_filter(v, 3, mode="nearest")
    c = ndimage.uniform_filter((~nan).astype(np.float64), 3, mode="nearest")
    with np.errstate(invalid="ignore", divide="ignore"):
        ring = np.where(c > 0, s / np.where(c > 0, c, 1.0), np.nan)
    return np.where(nan, ring, z)


def _render_dem(dem: Path, out: Path, style: str, zmin: float, zmax: float, res: float,
                progress: bool) -> None:
    """Render the float DEM copy to an 8-bit TIFF: grey+alpha (hillshade) or RGBA (colour)."""
    nb = 2 if style == "hillshade" else 4
    with quiet_gdal(), rasterio.open(dem) as ds:
        profile = {
            "driver": "GTiff", "width": ds.width, "height": ds.height, "count": nb,
            "dtype": "uint8", "tiled": True, "blockxsize": 256, "blockysize": 256,
            "interleave": "pixel", "BIGTIFF": "IF_SAFER",
            "photometric": "RGB" if nb == 4 else "MINISBLACK", "alpha": "UNASSOCIATED",
        }
        bar = tqdm(total=ds.height, unit="row", desc=f"rendering {style}", disable=not progress,
                   leave=False)
        try:
            with rasterio.open(out, "w", **profile) as dst:
                for r0, nr in _strips(ds.width, ds.height, 8 * 8):
                    a0, a1 = max(0, r0 - 1), min(ds.height, r0 + nr + 1)
                    z = ds.read(1, window=rasterio.windows.Window(0, a0, ds.width, a1 - a0))
                    z = z.astype(np.float64)
                    z[z == DEM_NODATA] = np.nan
                    valid = ~np.isnan(z)
                    if style == "hillshade":
                        hs = hillshade(_fill_ring(z), res)
                        rgb = np.rint(255.0 * np.nan_to_num(hs, nan=0.0)).astype(np.uint8)[None]
                    else:
                        rgb = np.moveaxis(colour_ramp(z, zmin, zmax), -1, 0)
                    alpha = np.where(valid, 255, 0).astype(np.uint8)
                    s = slice(r0 - a0, r0 - a0 + nr)
                    win = rasterio.windows.Window(0, r0, ds.width, nr)
                    dst.write(rgb[:, s], list(range(1, nb)), window=win)
                    dst.write(alpha[s], nb, window=win)
                    bar.update(nr)
        finally:
            bar.close()


# -- libvips ---------------------------------------------------------------------------------------
def _vips_direct(src: Path, plan: _Plan) -> tuple[pyvips.Image, dict[str, Any]] | None:
    """The source straight into libvips (8/16-bit GeoTIFF in the site grid), or None."""
    ds = plan.ds
    dtype = ds.dtypes[plan.colour[0] - 1]
    if plan.warped or ds.driver != "GTiff" or dtype not in ("uint8", "uint16"):
        return None
    if any(c == ColorInterp.palette for c in ds.colorinterp):
        return None
    try:
        im = pyvips.Image.new_from_file(str(src), access="sequential", fail_on="error")
    except pyvips.Error:
        return None
    if (im.width, im.height, im.bands) != (ds.width, ds.height, ds.count):
        return None
    extra: dict[str, Any] = {}
    if plan.colour == list(range(1, im.bands + 1)):
        colour = im  # all bands are colour: no band extraction in the pipeline
    else:
        colour = im[plan.colour[0] - 1]
        if len(plan.colour) > 1:
            colour = colour.bandjoin([im[b - 1] for b in plan.colour[1:]])
    alpha = im[plan.alpha - 1] if plan.alpha is not None else None
    if ds.nodata is not None and alpha is None:
        nod = (colour == ds.nodata)
        nod = nod.bandand() if nod.bands > 1 else nod
        alpha = nod.ifthenelse(0, 255).cast("uchar")
    if dtype == "uint16":
        lo, hi = percentile_limits(ds, plan.colour)
        scale = 255.0 / (hi - lo)
        colour = ((colour - lo) * scale + 0.5).cast("uchar")
        if alpha is not None and alpha.format != "uchar":
            alpha = (alpha > 0).ifthenelse(255, 0).cast("uchar")
        extra["stretch"] = [lo, hi]
    interp = "srgb" if colour.bands == 3 else "b-w"
    out = colour if alpha is None else colour.bandjoin(alpha)
    return out.copy(interpretation=interp), extra


def _load_tiff(path: Path) -> pyvips.Image:
    im = pyvips.Image.new_from_file(str(path), access="sequential", fail_on="error")
    return im.copy(interpretation="srgb" if im.bands >= 3 else "b-w")


def _finish_bands(im: pyvips.Image, fmt: str) -> pyvips.Image:
    """JPEG: no alpha (flattened on black).  WebP/PNG keep an alpha band only if the image has
    one: an opaque image is tiled without alpha (alpha costs WebP ~50% more encoding time) and
    only its edge tiles get one afterwards (:func:`_clear_padding`)."""
    has_alpha = im.bands in (2, 4)
    if fmt == "jpeg" and has_alpha:
        return im.flatten(background=[0] * (im.bands - 1)).cast("uchar")
    return im


def _clear_padding(root: Path, width: int, height: int, tile_size: int, zmax: int, fmt: str,
                   quality: int | None) -> None:
    """Give the edge tiles of an opaque pyramid an alpha band: 0 past the image edge.

    Only the last tile column and row of each level are re-encoded (a few hundred tiles for
    the paper's map); PNG is lossless, WebP re-encoded once at the same quality.
    """
    ext, q0 = FORMATS[fmt]
    q = quality if quality is not None else q0
    opts: dict[str, Any] = {"Q": q, "effort": WEBP_EFFORT} if fmt == "webp" else {}
    ts = tile_size
    for z in range(zmax + 1):
        lw, lh = level_shape(width, height, zmax, z)
        nx, ny = -(-lw // ts), -(-lh // ts)
        edge: set[tuple[int, int]] = set()
        if lw % ts:
            edge |= {(nx - 1, y) for y in range(ny)}
        if lh % ts:
            edge |= {(x, ny - 1) for x in range(nx)}
        for x, y in edge:
            f = root / str(z) / str(x) / f"{y}.{ext}"
            if not f.exists():
                continue
            tile = pyvips.Image.new_from_file(str(f), access="sequential")
            if tile.hasalpha():
                continue
            vw, vh = min(ts, lw - x * ts), min(ts, lh - y * ts)
            alpha = pyvips.Image.black(vw, vh).invert().embed(0, 0, ts, ts)
            out = tile.bandjoin(alpha.cast("uchar"))
            data = out.write_to_buffer(f".{ext}", **opts)
            tmp = f.with_name(f.name + ".tmp")
            tmp.write_bytes(data)
            os.replace(tmp, f)


def _dzsave(im: pyvips.Image, out: Path, fmt: str, quality: int | None, tile_size: int,
            guard: _Guard, desc: str, progress: bool,
            on_progress: Callable[[float], None] | None) -> None:
    ext, q0 = FORMATS[fmt]
    q = quality if quality is not None else q0
    opts = [f"Q={q}"] if q is not None else []
    if fmt == "webp":
        opts.append(f"effort={WEBP_EFFORT}")
    suffix = f".{ext}" + (f"[{','.join(opts)}]" if opts else "")
    bar = tqdm(total=100, unit="%", desc=desc, disable=not progress, leave=False)
    state = {"last": 0}

    def _eval(image: pyvips.Image, prog: Any) -> None:
        try:
            pct = int(prog.percent)
            if pct > state["last"]:
                bar.update(pct - state["last"])
                state["last"] = pct
            if on_progress is not None:
                on_progress(pct / 100.0)
        except BaseException as exc:  # re-raised after the kill
            guard.error = exc
        if guard.interrupted or guard.error is not None:
            image.set_kill(True)

    im.set_progress(True)
    im.signal_connect("eval", _eval)
    try:
        im.dzsave(str(out), layout="google", tile_size=tile_size, overlap=0, depth="onetile",
                  suffix=suffix, background=[0] * im.bands, skip_blanks=-1, keep="none")
    except pyvips.Error:
        guard.reraise()
        raise
    finally:
        bar.close()
    guard.reraise()


def _remap(gdir: Path, out: Path, ext: str, zmax: int) -> None:
    """Rename dzsave's ``z/y/x.ext`` (google layout) to ``z/x/y.ext``."""
    levels = sorted(int(d.name) for d in os.scandir(gdir) if d.name.isdigit())
    if levels != list(range(zmax + 1)):
        raise RuntimeError(f"dzsave wrote levels {levels}, expected 0..{zmax}")
    for z in levels:
        zsrc, zdst = gdir / str(z), out / str(z)
        zdst.mkdir()
        made: set[str] = set()
        for ydir in os.scandir(zsrc):
            y = ydir.name
            for f in os.scandir(ydir.path):
                x = f.name.partition(".")[0]
                if x not in made:
                    os.mkdir(zdst / x)
                    made.add(x)
                os.rename(f.path, zdst / x / f"{y}.{ext}")
    shutil.rmtree(gdir)
    for extra in ("vips-properties.xml", "blank.png"):
        (out / extra).unlink(missing_ok=True)


# -- the builder ------------------------------------------------------------
def build_pyramid(
    src: Path,
    dest: Path,
    *,
    tile_size: int = 256,
    fmt: str = "webp",
    quality: int | None = None,
    site: SiteFrame | None = None,
    pixel_size: float | None = None,
    origin: tuple[float, float] | None = None,
    progress: bool = True,
    kind: str = "image",
    dem_style: str = "hillshade",
    dem_copy: Path | None = None,
    dem_ref: str | None = None,
    disk_free: Callable[[Path], int] | None = None,
    on_progress: Callable[[float], None] | None = None,
) -> dict[str, Any]:
    """Cut ``src`` into a tile pyramid in the folder ``dest``; return its pyramid.json dict.

    ``site`` is the site frame to place the image in (None: the frame the image itself would
    define, see :func:`default_site`); an image in another CRS is reprojected into it.
    ``pixel_size``/``origin`` place an image by hand (metres per pixel, site metres of the
    top-left corner) and are required when it has no georeferencing.  ``kind="dem"`` renders a
    single-band height grid as shaded relief (``dem_style="hillshade"``) or a colour ramp
    (``"colour"``) and, with ``dem_copy``, keeps the float heights there as a GeoTIFF in the site
    CRS (``dem_ref`` is the name recorded in pyramid.json, default ``dem_copy``'s file name).

    Atomic: built in a temporary sibling of ``dest``, pyramid.json written last, renamed into
    place; on error or Ctrl-C the temporary is removed and ``dest`` is untouched.
    ``disk_free(path) -> bytes`` (default :func:`shutil.disk_usage`) is checked against an
    estimate first (:class:`DiskSpaceError`).  ``on_progress(fraction)`` is called while tiling;
    an exception it raises aborts the build cleanly.
    """
    src, dest = Path(src), Path(dest)
    if fmt not in FORMATS:
        raise InputError(f"unknown tile format {fmt!r} (choose webp, jpeg or png)")
    if not (16 <= int(tile_size) <= 8192):
        raise InputError(f"tile size must be between 16 and 8192 pixels, not {tile_size}")
    if kind not in ("image", "dem"):
        raise InputError(f"unknown layer kind {kind!r} (image or dem)")
    if dem_style not in ("hillshade", "colour"):
        raise InputError(f"unknown DEM style {dem_style!r} (hillshade or colour)")
    if quality is not None and not (1 <= quality <= 100):
        raise InputError(f"quality must be 1..100, not {quality}")
    tile_size = int(tile_size)
    with contextlib.ExitStack() as stack:
        # bounded GDAL block cache (its default is 5% of RAM); threaded JPEG 2000 decoding
        stack.enter_context(rasterio.Env(GDAL_CACHEMAX=GDAL_CACHE_MB, GDAL_NUM_THREADS="ALL_CPUS"))
        ds = stack.enter_context(open_raster(src))
        plan = _plan(ds, src, site, pixel_size, origin, stack)
        if kind == "dem" and len(plan.colour) != 1:
            raise InputError(f"{src}: a DEM must have one band of heights, it has {ds.count}")
        if plan.width * plan.height == 0:
            raise InputError(f"{src}: the image is empty ({plan.width} x {plan.height})")
        direct = kind == "image" and _could_be_direct(plan)
        need = _estimate_bytes(plan, fmt, tile_size, kind, direct, dem_copy is not None)
        dest.parent.mkdir(parents=True, exist_ok=True)
        _check_disk(src, dest.parent, need, disk_free or _disk_free)
        _clean_stale(dest)
        if dem_copy is not None:
            dem_copy.parent.mkdir(parents=True, exist_ok=True)
            _clean_stale(dem_copy)
        tmp = _tmp_sibling(dest)
        dem_tmp = _tmp_sibling(dem_copy) if dem_copy is not None else None
        tmp.mkdir()
        try:
            info = _build_into(src, tmp, plan, tile_size, fmt, quality, kind, dem_style,
                               dem_tmp, progress, on_progress)
            if kind == "dem":
                ref = dem_ref or (dem_copy.name if dem_copy is not None else None)
                info["dem"] = {"file": ref if dem_copy is not None else None,
                               **info.pop("_dem"), "style": dem_style}
            (tmp / "pyramid.json").write_text(json.dumps(info, indent=1))
            if dem_copy is not None and dem_tmp is not None:
                dem_copy.parent.mkdir(parents=True, exist_ok=True)
                os.replace(dem_tmp, dem_copy)
            _swap_into_place(tmp, dest)
        except BaseException as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            if dem_tmp is not None:
                dem_tmp.unlink(missing_ok=True)
            if isinstance(exc, pyvips.Error):
                raise _vips_error(src, exc) from exc
            if isinstance(exc, OSError) and not isinstance(exc, RovermapError) and \
                    exc.errno == 28:
                raise DiskSpaceError(f"{src}: the disk filled up while building {dest}; "
                                     "nothing was left behind") from exc
            raise
    return info


def _could_be_direct(plan: _Plan) -> bool:
    ds = plan.ds
    return (not plan.warped and ds.driver == "GTiff"
            and ds.dtypes[plan.colour[0] - 1] in ("uint8", "uint16"))


def _vips_error(src: Path, exc: pyvips.Error) -> RovermapError:
    msg = f"{exc.message} {exc.detail}".strip()
    if "No space left" in msg:
        return DiskSpaceError(f"{src}: the disk filled up while tiling it; nothing was left behind")
    return InputError(f"{src}: cannot read or tile its pixels (truncated or corrupt file?): "
                      f"{' '.join(msg.split())[:300]}")


def _swap_into_place(tmp: Path, dest: Path) -> None:
    if dest.exists():
        old = _tmp_sibling(dest, "old")
        os.rename(dest, old)
        os.rename(tmp, dest)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(tmp, dest)


def _build_into(src: Path, tmp: Path, plan: _Plan, tile_size: int, fmt: str,
                quality: int | None, kind: str, dem_style: str, dem_tmp: Path | None,
                progress: bool, on_progress: Callable[[float], None] | None) -> dict[str, Any]:
    extra: dict[str, Any] = {}
    if kind == "dem":
        dem_path = dem_tmp if dem_tmp is not None else tmp / "_dem.tif"
        zmin, zmax = _copy_dem(plan, src, dem_path, progress)
        _render_dem(dem_path, tmp / "_render.tif", dem_style, zmin, zmax, plan.resolution,
                    progress)
        if dem_tmp is None:
            dem_path.unlink()
        im = _load_tiff(tmp / "_render.tif")
        extra["_dem"] = {"min": zmin, "max": zmax}
    else:
        got = _vips_direct(src, plan)
        if got is None:
            extra = _stream_to_tiff(plan, src, tmp / "_source.tif", progress)
            im = _load_tiff(tmp / "_source.tif")
        else:
            im, extra = got
    im = _finish_bands(im, fmt)
    im_bands = im.bands
    zmax = max_zoom_for(plan.width, plan.height, tile_size)
    with _Guard() as guard:
        _dzsave(im, tmp / "_google", fmt, quality, tile_size, guard, f"tiling {src.name}",
                progress, on_progress)
    del im
    for f in ("_source.tif", "_render.tif"):
        (tmp / f).unlink(missing_ok=True)
    ext = FORMATS[fmt][0]
    _remap(tmp / "_google", tmp, ext, zmax)
    if fmt != "jpeg" and im_bands in (1, 3):
        _clear_padding(tmp, plan.width, plan.height, tile_size, zmax, fmt, quality)
    if fmt == "jpeg":
        bands = 3 if len(plan.colour) >= 3 or (kind == "dem" and dem_style == "colour") else 1
    elif fmt == "webp":
        bands = 4
    else:
        bands = 4 if len(plan.colour) >= 3 or (kind == "dem" and dem_style == "colour") else 2
    info: dict[str, Any] = {
        "kind": kind, "format": fmt, "ext": ext, "tile_size": tile_size,
        "width": plan.width, "height": plan.height, "max_zoom": zmax,
        "resolution": plan.resolution, "extent": [round(float(v), 6) for v in plan.extent],
        "path": "{z}/{x}/{y}." + ext, "bands": bands, "dtype": "uint8", "source": src.name,
        "georef": plan.georef, "reprojected": plan.warped,
        "quality": quality if quality is not None else FORMATS[fmt][1],
    }
    return info | extra


# -- project layers ------------------------------------------------------------
def _default_name(path: Path) -> str:
    return path.stem if path.suffix else path.name


def _unique_id(project: Project, name: str) -> str:
    base = slugify(name)
    taken = {lay["id"] for lay in project.layers()}
    lid, n = base, 1
    while lid in taken or (project.tiles_dir / lid).exists():
        n += 1
        lid = f"{base}-{n}"
    return lid


def add_image_layer(
    project: Project,
    path: Path,
    *,
    name: str | None = None,
    kind: str = "image",
    fmt: str = "webp",
    tile_size: int = 256,
    pixel_size: float | None = None,
    origin: tuple[float, float] | None = None,
    dem_style: str = "hillshade",
    progress: bool = True,
    quality: int | None = None,
    disk_free: Callable[[Path], int] | None = None,
) -> dict[str, Any]:
    """Build a basemap (or DEM) layer's pyramid in the project and register it.

    The first basemap of a project defines the site frame (:func:`default_site`); later ones
    are placed (and if need be reprojected) in it.  The layer id is a unique slug of ``name``
    (default: the file name without extension).  A DEM's float heights are kept as
    ``DATA/imports/<layer id>.tif``.  Returns the registered layer (``project.layer(id)``:
    ``{id, name, kind, position, visible, opacity, source, info: <pyramid.json>}``).
    """
    path = Path(path).absolute()
    name = name or _default_name(path)
    site = project.site
    new_site = site is None
    if site is None:
        site = default_site(path, pixel_size=pixel_size, origin=origin)
    lid = _unique_id(project, name)
    dest = project.tiles_dir / lid
    dem_copy = project.imports_dir / f"{lid}.tif" if kind == "dem" else None
    info = build_pyramid(
        path, dest, tile_size=tile_size, fmt=fmt, quality=quality, site=site,
        pixel_size=pixel_size, origin=origin, progress=progress, kind=kind,
        dem_style=dem_style, dem_copy=dem_copy,
        dem_ref=f"imports/{lid}.tif" if dem_copy is not None else None, disk_free=disk_free)
    try:
        if new_site:
            project.set_site(site)
        project.add_layer(lid, name, kind, info=info, source=str(path))
    except BaseException:
        shutil.rmtree(dest, ignore_errors=True)
        if dem_copy is not None:
            dem_copy.unlink(missing_ok=True)
        raise
    return project.layer(lid)


def remove_layer(project: Project, layer_id: str) -> dict[str, Any]:
    """Unregister an image/DEM layer and delete its pyramid (and kept DEM); return the layer."""
    lay = project.layer(layer_id)
    if lay["kind"] == "mosaic":
        raise NotFoundError(f"{layer_id!r} is a Navcam mosaic, not a basemap layer")
    folder = project.tiles_dir / layer_id
    trash = _tmp_sibling(folder, "old") if folder.exists() else None
    if trash is not None:
        os.rename(folder, trash)
    project.remove_layer(layer_id)
    if trash is not None:
        shutil.rmtree(trash, ignore_errors=True)
    dem = (lay["info"].get("dem") or {}).get("file")
    if dem:
        f = (project.root / dem).resolve()
        if f.is_relative_to(project.imports_dir.resolve()):
            f.unlink(missing_ok=True)
    return lay
