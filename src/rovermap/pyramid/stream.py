"""Streaming a source into libvips and cutting it into tiles (the read + tile pipeline).

Inputs libvips reads itself (8/16-bit GeoTIFF already in the site grid) go straight in
(:func:`_vips_direct`).  Anything else (JPEG 2000, PDS3 IMG, floats, reprojections, rendered
DEMs) is decoded while libvips tiles it: a reader thread reads full-width windows on the
source's block (codestream tile) rows (:func:`plan_windows`, GDAL decoding with all cores),
makes them 8-bit (:func:`source_strips`, :func:`dem_strips`) and streams them as one
uncompressed PNG through a pipe into libvips' sequential PNG loader (:class:`_PngFeed`), so the
next windows decode while ``dzsave`` cuts the current ones; memory is a few windows plus
libvips' strip buffers, independent of the image height, and no temporary copy is written.
``dzsave`` writes the pyramid in strips (``google`` layout, ``z/y/x``), renamed to ``z/x/y``
afterwards (:func:`_remap`, renames only), and the edge tiles of opaque images get an alpha
band (:func:`_clear_padding`).  :func:`_build_into` runs it all inside a temporary folder and
returns the pyramid.json dict.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import queue
import select
import shutil
import struct
import threading
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyvips
import rasterio
import rasterio.windows
from rasterio.enums import ColorInterp, MaskFlags
from tqdm import tqdm

from ..build import InterruptGuard
from ..errors import DiskSpaceError, InputError, RovermapError
from ..raster import colour_ramp, hillshade, percentile_limits, quiet_gdal, stretch_to_uint8
from .plan import (
    FORMATS,
    WEBP_EFFORT,
    PyramidOptions,
    _Plan,
    _read_error,
    level_shape,
    max_zoom_for,
)
from .render import DEM_NODATA, _copy_dem, _fill_ring

__all__ = ["STRIP_BYTES", "dem_strips", "plan_windows", "png_header", "source_strips"]


STRIP_BYTES = 16 * 2**20
"""Decoded bytes per window the reader hands to libvips (at least one row of source blocks)."""

_IDAT_BYTES = 4 * 2**20  # PNG IDAT chunk payload limit
_PIPE_BYTES = 2**20  # pipe buffer asked for (Linux F_SETPIPE_SZ; the default maximum)
_QUEUE_DEPTH = 2  # windows decoded ahead of the one libvips is reading


def plan_windows(width: int, height: int, block_height: int, bytes_per_px: int,
                 budget: int = STRIP_BYTES) -> list[tuple[int, int]]:
    """Full-width row windows ``(row0, rows)`` covering ``height`` rows, top to bottom.

    Each window but the last is ``k * block_height`` rows with ``k >= 1`` the largest integer
    with ``k * block_height * width * bytes_per_px <= budget`` (one block row when even that
    is over budget): windows start on the source's block (codestream tile) boundaries, so no
    block is decoded twice, and the decoded bytes per window are bounded by
    ``max(budget, block_height * width * bytes_per_px)``, independent of the image height.

    Examples
    --------
    >>> plan_windows(1000, 2500, 1024, 1, budget=2_200_000)
    [(0, 2048), (2048, 452)]
    >>> plan_windows(4000, 5000, 1024, 8, budget=1000)  # over budget: one block row
    [(0, 1024), (1024, 1024), (2048, 1024), (3072, 1024), (4096, 904)]
    >>> plan_windows(100, 7, 1, 1, budget=300)  # line-interleaved raw (block = one line)
    [(0, 3), (3, 3), (6, 1)]
    """
    bh = max(1, min(int(block_height), int(height)))
    k = max(1, budget // max(1, bh * width * bytes_per_px))
    rows = k * bh
    return [(r0, min(rows, height - r0)) for r0 in range(0, height, rows)]


def _png_chunk(tag: bytes, data: bytes | memoryview) -> bytes:
    crc = zlib.crc32(data, zlib.crc32(tag))
    return struct.pack(">I", len(data)) + tag + bytes(data) + struct.pack(">I", crc)


def png_header(width: int, height: int, bands: int) -> bytes:
    """PNG signature + IHDR for 8-bit ``bands`` (1 grey, 2 grey+alpha, 3 RGB, 4 RGBA).

    Examples
    --------
    >>> h = png_header(3, 2, 1)
    >>> h[:8] == b"\\x89PNG\\r\\n\\x1a\\n", len(h)
    (True, 33)
    """
    ctype = {1: 0, 2: 4, 3: 2, 4: 6}[bands]
    ihdr = struct.pack(">IIBBBBB", width, height, 8, ctype, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr)


def source_strips(plan: _Plan, src: Path, stretch: tuple[float, float] | None,
                  alpha: bool, zero_masked: bool = False) -> Iterator[npt.NDArray[np.uint8]]:
    """The source as 8-bit ``(rows, width, bands)`` strips, top to bottom.

    Windows of :func:`plan_windows` on the source's block rows; GDAL decodes each with all
    cores (``GDAL_NUM_THREADS``); a 16-bit source is stretched through a 65536-entry lookup
    table (the values of :func:`stretch_to_uint8`), a float one by :func:`stretch_to_uint8`;
    with ``alpha`` the last band is the dataset mask (0 where a float is not finite); with
    ``zero_masked`` instead, masked pixels are 0 and there is no alpha band (a JPEG pyramid of a
    0/255 mask: what flattening on black gives, without libvips' float flatten).
    """
    ds = plan.ds
    dtype = np.dtype(ds.dtypes[plan.colour[0] - 1])
    lut = None
    if stretch is not None and dtype.kind in "ui" and dtype.itemsize <= 2:
        info = np.iinfo(dtype)
        lut = stretch_to_uint8(np.arange(info.min, info.max + 1, dtype=np.float64), *stretch)
    nb = len(plan.colour) + (1 if alpha and not zero_masked else 0)
    bh = ds.block_shapes[plan.colour[0] - 1][0] if not plan.warped else 256
    windows = plan_windows(plan.width, plan.height, bh,
                           len(plan.colour) * dtype.itemsize + (1 if alpha else 0))
    # a block cache of a few windows: decoded blocks are read once, and GDAL's default keeps
    # them (up to GDAL_CACHEMAX) long after libvips has tiled them
    biggest = max(n for _, n in windows) * plan.width * len(plan.colour) * dtype.itemsize
    cache_mb = max(64, -(-3 * biggest // 2**20))
    with rasterio.Env(GDAL_NUM_THREADS="ALL_CPUS", GDAL_CACHEMAX=cache_mb), quiet_gdal():
        for r0, nr in windows:
            win = rasterio.windows.Window(0, r0, plan.width, nr)
            try:
                a = ds.read(plan.colour, window=win)
                m = ds.dataset_mask(window=win) if alpha else None
            except rasterio.errors.RasterioError as exc:
                raise _read_error(src, exc) from exc
            if lut is not None:
                a = lut[a.astype(np.int64) - info.min if dtype.kind == "i" else a]
            elif stretch is not None:
                if m is not None and a.dtype.kind == "f":
                    m = np.where(np.isfinite(a).all(axis=0), m, 0).astype(np.uint8)
                a = stretch_to_uint8(a, *stretch)
            out = np.empty((nr, plan.width, nb), np.uint8)
            out[..., :a.shape[0]] = np.moveaxis(a, 0, -1)
            if m is not None and zero_masked:
                out[m == 0] = 0
            elif m is not None:
                out[..., -1] = m
            yield out


def dem_strips(dem: Path, style: str, zmin: float, zmax: float,
               res: float) -> Iterator[npt.NDArray[np.uint8]]:
    """The float DEM copy rendered as 8-bit strips: grey+alpha (hillshade) or RGBA (colour).

    The same pixels as :func:`rovermap.pyramid.render._render_dem` (a one-row halo for the
    hillshade's 3x3 gradient, NaN cells next to valid ones filled first), without its TIFF.
    """
    nb = 2 if style == "hillshade" else 4
    with quiet_gdal(), rasterio.open(dem) as ds:
        for r0, nr in plan_windows(ds.width, ds.height, 256, 8 * 8):
            a0, a1 = max(0, r0 - 1), min(ds.height, r0 + nr + 1)
            z = ds.read(1, window=rasterio.windows.Window(0, a0, ds.width, a1 - a0))
            z = z.astype(np.float64)
            z[z == DEM_NODATA] = np.nan
            s = slice(r0 - a0, r0 - a0 + nr)
            out = np.empty((nr, ds.width, nb), np.uint8)
            if style == "hillshade":
                hs = hillshade(_fill_ring(z), res)[s]
                out[..., 0] = np.rint(255.0 * np.nan_to_num(hs, nan=0.0)).astype(np.uint8)
            else:
                out[..., :3] = colour_ramp(z[s], zmin, zmax)
            out[..., -1] = np.where(np.isnan(z[s]), 0, 255).astype(np.uint8)
            yield out


class _PngFeed:
    """Stream 8-bit strips to libvips as one PNG, produced in a thread while libvips tiles.

    A reader thread pulls ``strips`` (each ``(rows, width, bands)`` uint8, e.g.
    :func:`source_strips`: GDAL decoding with all cores) and wraps them as uncompressed
    ("stored") deflate in PNG IDAT chunks; a writer thread writes those into a pipe that
    libvips' PNG loader reads sequentially.  Up to :data:`_QUEUE_DEPTH` chunks wait between
    them, so the next strips decode while libvips tiles the current one.  Errors in the threads
    are kept in :attr:`error` (:meth:`reraise`); :meth:`close` stops both threads.
    """

    def __init__(self, width: int, height: int, bands: int,
                 strips: Iterator[npt.NDArray[np.uint8]], desc: str, progress: bool) -> None:
        self.width, self.height, self.bands, self._strips = width, height, bands, strips
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._queue: queue.Queue[bytes | None] = queue.Queue(maxsize=_QUEUE_DEPTH)
        self._bar = tqdm(total=height, unit="row", desc=desc, disable=not progress,
                         leave=False)
        rfd, self._wfd = os.pipe()
        with contextlib.suppress(OSError, AttributeError):
            fcntl.fcntl(self._wfd, fcntl.F_SETPIPE_SZ, _PIPE_BYTES)
        os.set_blocking(self._wfd, False)
        try:
            self.source = pyvips.Source.new_from_descriptor(rfd)  # libvips keeps a dup
        finally:
            os.close(rfd)
        self._threads = [threading.Thread(target=self._read, name="rovermap-decode",
                                          daemon=True),
                         threading.Thread(target=self._write, name="rovermap-feed",
                                          daemon=True)]
        self._put(png_header(width, height, bands))
        for t in self._threads:
            t.start()

    def image(self) -> pyvips.Image:
        """The stream as a sequential libvips image (read by libvips as it tiles)."""
        im = pyvips.Image.new_from_source(self.source, "", access="sequential")
        if (im.width, im.height, im.bands) != (self.width, self.height, self.bands):
            raise RuntimeError("the PNG stream does not match the source")
        return im

    def _put(self, item: bytes | None) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _read(self) -> None:
        comp = zlib.compressobj(0)
        done = 0
        try:
            for px in self._strips:
                if self._stop.is_set():
                    return
                nr = px.shape[0]
                if px.shape[1:] != (self.width, self.bands) or done + nr > self.height:
                    raise RuntimeError(f"strip of shape {px.shape} at row {done}")
                rows = np.empty((nr, self.width * self.bands + 1), np.uint8)
                rows[:, 0] = 0  # PNG filter type None
                rows[:, 1:] = px.reshape(nr, -1)
                del px
                done += nr
                data = comp.compress(rows.data.cast("B"))
                del rows
                if done == self.height:
                    data += comp.flush()
                for i in range(0, len(data), _IDAT_BYTES):
                    if not self._put(_png_chunk(b"IDAT", data[i:i + _IDAT_BYTES])):
                        return
                del data
                self._bar.update(nr)
            if done != self.height:
                raise RuntimeError(f"strips end at row {done} of {self.height}")
            self._put(_png_chunk(b"IEND", b""))
        except BaseException as exc:
            self.error = exc
        finally:
            self._put(None)

    def _write(self) -> None:
        fd = self._wfd
        try:
            while not self._stop.is_set():
                try:
                    item = self._queue.get(timeout=0.1)
                except queue.Empty:
                    continue
                if item is None:
                    return
                view, off = memoryview(item), 0
                while off < len(view):
                    if self._stop.is_set():
                        return
                    if not select.select([], [fd], [], 0.1)[1]:
                        continue
                    try:
                        off += os.write(fd, view[off:off + _PIPE_BYTES])
                    except BlockingIOError:
                        continue
        except BrokenPipeError:
            pass  # libvips stopped reading (an error or Ctrl-C there is reported by dzsave)
        except BaseException as exc:
            self.error = self.error or exc
        finally:
            os.close(fd)

    def reraise(self) -> None:
        """Raise the reader's error (a truncated JPEG 2000, ...), if it had one."""
        if self.error is not None:
            raise self.error

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=10.0)
        self._bar.close()


def _stretch_limits(ds: Any, colour: list[int]) -> tuple[float, float]:
    """Percentile stretch limits; for JPEG 2000 from full-resolution blocks.

    GDAL's JP2OpenJPEG reads reduced resolution levels of a tiled codestream very slowly in
    this build (minutes for 16 Mpx), so :func:`percentile_limits` reading a decimated overview
    is replaced by up to 9 full-resolution blocks on a 3 x 3 grid (every 4th pixel of each).
    """
    if ds.driver != "JP2OpenJPEG":
        return percentile_limits(ds, colour)
    bh, bw = ds.block_shapes[colour[0] - 1]
    bh, bw = min(bh, 1024, ds.height), min(bw, 1024, ds.width)
    vals = []
    for fy in (0.1, 0.5, 0.9):
        for fx in (0.1, 0.5, 0.9):
            r0 = min(ds.height - bh, int(fy * ds.height) // bh * bh)
            c0 = min(ds.width - bw, int(fx * ds.width) // bw * bw)
            win = rasterio.windows.Window(c0, r0, bw, bh)
            a = ds.read(colour, window=win, masked=True)[:, ::4, ::4]
            vals.append(np.ma.compressed(a).astype(np.float64))
    v = np.concatenate(vals)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return 0.0, 1.0
    lo, hi = (float(x) for x in np.percentile(v, [0.5, 99.5]))
    return (lo, hi) if hi > lo else (lo, lo + 1.0)


def _needs_alpha(plan: _Plan) -> bool:
    """True unless every colour band is wholly valid (no nodata, mask or alpha band)."""
    ds = plan.ds
    if plan.alpha is not None or ds.nodata is not None or plan.warped:
        return True
    if np.dtype(ds.dtypes[plan.colour[0] - 1]).kind == "f":
        return True
    return not all(ds.mask_flag_enums[b - 1] == [MaskFlags.all_valid] for b in plan.colour)


def _stream_source(plan: _Plan, src: Path, progress: bool, jpeg: bool = False
                   ) -> tuple[_PngFeed, pyvips.Image, dict[str, Any]]:
    """Start streaming the source into libvips (8-bit colour bands [+ alpha])."""
    ds = plan.ds
    dtype = np.dtype(ds.dtypes[plan.colour[0] - 1])
    stretch = None
    if dtype != np.uint8:
        try:
            stretch = _stretch_limits(ds, plan.colour)
        except rasterio.errors.RasterioError as exc:
            raise _read_error(src, exc) from exc
    alpha = _needs_alpha(plan)
    zero = jpeg and plan.alpha is None  # nodata / mask only: 0 or 255
    feed = _PngFeed(plan.width, plan.height, len(plan.colour) + (1 if alpha and not zero else 0),
                    source_strips(plan, src, stretch, alpha, zero), f"reading {src.name}",
                    progress)
    try:
        im = feed.image()
    except BaseException:
        feed.close()
        feed.reraise()
        raise
    im = im.copy(interpretation="srgb" if len(plan.colour) >= 3 else "b-w")
    return feed, im, {"stretch": list(stretch)} if stretch is not None else {}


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
            guard: InterruptGuard, desc: str, progress: bool,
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


def _could_be_direct(plan: _Plan) -> bool:
    """True: an image layer needs no temporary copy (libvips reads it or it is streamed)."""
    return True


def _vips_error(src: Path, exc: pyvips.Error) -> RovermapError:
    msg = f"{exc.message} {exc.detail}".strip()
    if "No space left" in msg:
        return DiskSpaceError(f"{src}: the disk filled up while tiling it; nothing was left behind")
    return InputError(f"{src}: cannot read or tile its pixels (truncated or corrupt file?): "
                      f"{' '.join(msg.split())[:300]}")


def _build_into(src: Path, tmp: Path, plan: _Plan, opts: PyramidOptions,
                dem_tmp: Path | None) -> dict[str, Any]:
    """Read ``src`` through ``plan`` and tile it into the folder ``tmp``; return pyramid.json's
    dict (without the ``dem`` entry: a DEM's range is under the private key ``_dem``)."""
    kind, fmt, quality, tile_size = opts.kind, opts.fmt, opts.quality, opts.tile_size
    dem_style, progress = opts.dem_style, opts.progress
    extra: dict[str, Any] = {}
    feed: _PngFeed | None = None
    try:
        if kind == "dem":
            dem_path = dem_tmp if dem_tmp is not None else tmp / "_dem.tif"
            zmin, zmax = _copy_dem(plan, src, dem_path, progress)
            nb = 2 if dem_style == "hillshade" else 4
            feed = _PngFeed(plan.width, plan.height, nb,
                            dem_strips(dem_path, dem_style, zmin, zmax, plan.resolution),
                            f"rendering {dem_style}", progress)
            im = feed.image().copy(interpretation="srgb" if nb == 4 else "b-w")
            extra["_dem"] = {"min": zmin, "max": zmax}
        else:
            got = _vips_direct(src, plan)
            if got is None:
                feed, im, extra = _stream_source(plan, src, progress, fmt == "jpeg")
            else:
                im, extra = got
        im = _finish_bands(im, fmt)
        im_bands = im.bands
        zmax = max_zoom_for(plan.width, plan.height, tile_size)
        with InterruptGuard() as guard:
            try:
                _dzsave(im, tmp / "_google", fmt, quality, tile_size, guard,
                        f"tiling {src.name}", progress, opts.on_progress)
            except pyvips.Error:
                if feed is not None:
                    feed.reraise()  # the reader's error (truncated file, ...) comes first
                raise
        del im
    finally:
        if feed is not None:
            feed.close()
    if feed is not None:
        feed.reraise()
    if kind == "dem" and dem_tmp is None:
        (tmp / "_dem.tif").unlink()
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
