"""Streaming a source into libvips and cutting it into tiles (the read + tile pipeline).

Inputs libvips reads itself go straight in (:func:`_vips_direct`): 8/16-bit GeoTIFF already in
the site grid, and one-band PDS3 images stored as plain lines (``rawload`` of the ``.IMG``,
layout from its label checked against GDAL, :func:`_pds_raw_layout`; the mapped pages behind
the rows libvips has read are dropped, :class:`_MappedTrim`).  Anything else (JPEG 2000, other
PDS3, floats, reprojections, rendered DEMs) is decoded while libvips tiles it: a reader thread
reads full-width windows on the source's block (codestream tile) rows (:func:`plan_windows`,
GDAL decoding with all cores; a single-tile JPEG 2000 codestream by one OpenJPEG codec in
full-width strips, :mod:`.openjpeg`), makes them 8-bit (:func:`source_strips`,
:func:`dem_strips`) and streams them as one PNG of stored (uncompressed) deflate blocks
through a pipe into libvips' sequential PNG loader (:class:`_PngFeed`,
:func:`stored_deflate`: one copy of the pixels), so the next windows decode while ``dzsave``
cuts the current ones; memory is a few windows plus libvips' strip buffers, independent of the
image height, and no temporary copy is written.  ``dzsave`` writes the pyramid in strips
(``google`` layout, ``z/y/x``; JPEG tiles by its direct encoder, :func:`_dzsave_args`),
renamed to ``z/x/y`` afterwards (:func:`_remap`, renames only), and the edge tiles of opaque
images get an alpha band (:func:`_clear_padding`).  A source libvips reads itself is cut by
two pipelines side by side (:func:`_cuts`): its full-resolution level alone, and the pyramid
of :func:`half_level` of a second read of it (dzsave's own 2 x 2 shrink, exactly), so both
cores are busy and dzsave's ``tile * 2**Z`` google canvas is never shrunk at full resolution;
the tiles are those of one ``dzsave``.  The build's files are flushed to disk while it runs
(:func:`rovermap.build.early_writeback`).
:func:`_build_into` runs it all inside a temporary folder and returns the pyramid.json dict.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import math
import mmap
import os
import queue
import re
import select
import shutil
import struct
import threading
import zlib
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyvips
import rasterio
import rasterio.windows
from rasterio.enums import ColorInterp, MaskFlags
from tqdm import tqdm

from ..build import InterruptGuard, early_writeback
from ..errors import DiskSpaceError, InputError, RovermapError
from ..raster import colour_ramp, hillshade, percentile_limits, quiet_gdal, stretch_to_uint8
from .openjpeg import open_strips, strip_rows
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

__all__ = ["STRIP_BYTES", "dem_strips", "half_level", "plan_windows", "png_header",
           "source_strips", "stored_deflate"]


STRIP_BYTES = 16 * 2**20
"""Decoded bytes per window the reader hands to libvips (at least one row of source blocks)."""

_IDAT_BYTES = 4 * 2**20  # PNG IDAT chunk payload limit
_PIPE_BYTES = 2**20  # pipe buffer asked for (Linux F_SETPIPE_SZ; the default maximum)
_QUEUE_DEPTH = 2  # windows decoded ahead of the one libvips is reading
_Item = bytes | list[bytes | memoryview] | None  # a chunk (or its pieces) for the pipe; None: end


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


_STORED_MAX = 65535  # bytes of one stored deflate block


def stored_deflate(px: npt.NDArray[np.uint8], final: bool) -> npt.NDArray[np.uint8]:
    """PNG scanlines of ``px`` (``(rows, width, bands)`` uint8, filter type None) as stored
    ("uncompressed") deflate blocks, in one copy of the pixels.

    Each scanline is ``0x00`` then its ``width * bands`` bytes (``L`` bytes in all); it is
    cut into ``ceil(L / 65535)`` stored blocks, each a 5-byte header (``BFINAL/BTYPE=00``,
    ``LEN``, ``NLEN = ~LEN``, little-endian) and its bytes (RFC 1951 section 3.2.4); with
    ``final`` the very last block has BFINAL set.  The zlib wrapper (header, Adler-32 of the
    scanlines) is the caller's.

    Examples
    --------
    >>> import zlib
    >>> px = np.arange(24, dtype=np.uint8).reshape(2, 4, 3)
    >>> raw = zlib.decompress(stored_deflate(px, True).tobytes(), -15)
    >>> raw == b"\\0" + px[0].tobytes() + b"\\0" + px[1].tobytes()
    True
    """
    rows = px.shape[0]
    flat = px.reshape(rows, px.shape[1] * px.shape[2])
    line = flat.shape[1] + 1
    cuts = [*range(0, line, _STORED_MAX), line]
    nblk = len(cuts) - 1
    out = np.empty((rows, line + 5 * nblk), np.uint8)
    at = 0
    for j in range(nblk):
        a, b = cuts[j], cuts[j + 1]
        n = b - a
        out[:, at] = 0
        out[:, at + 1:at + 5] = np.frombuffer(struct.pack("<HH", n, n ^ 0xFFFF), np.uint8)
        if j == 0:
            out[:, at + 5] = 0  # filter type None
            out[:, at + 6:at + 5 + n] = flat[:, :n - 1]
        else:
            out[:, at + 5:at + 5 + n] = flat[:, a - 1:b - 1]
        at += 5 + n
    if final and rows:
        out[-1, line + 5 * nblk - 5 - (cuts[-1] - cuts[-2])] = 1
    return out.reshape(-1)


def _adler32(px: npt.NDArray[np.uint8], value: int) -> int:
    """Running Adler-32 of the scanlines (filter byte 0 + row bytes) of ``px``."""
    flat = px.reshape(px.shape[0], px.shape[1] * px.shape[2])
    for row in flat:
        value = zlib.adler32(row.data, zlib.adler32(b"\0", value))
    return value


def _nodata_mask_only(ds: Any, colour: list[int]) -> bool:
    """True when the dataset mask of ``colour`` comes from a nodata value alone."""
    return ds.nodata is not None and all(
        ds.mask_flag_enums[b - 1] == [MaskFlags.nodata] for b in colour)


def source_strips(plan: _Plan, src: Path, stretch: tuple[float, float] | None,
                  alpha: bool, zero_masked: bool = False) -> Iterator[npt.NDArray[np.uint8]]:
    """The source as 8-bit ``(rows, width, bands)`` strips, top to bottom.

    Windows of :func:`plan_windows` on the source's block rows; GDAL decodes each with all
    cores (``GDAL_NUM_THREADS``), except a single-tile JPEG 2000 codestream, which one
    OpenJPEG codec decodes in full-width strips (:mod:`.openjpeg`, about half GDAL's CPU
    time); a 16-bit source is stretched through a 65536-entry lookup table (the values of
    :func:`stretch_to_uint8`), a float one by :func:`stretch_to_uint8`; with ``alpha`` the
    last band is the dataset mask (0 where a float is not finite; computed from the pixels
    when it only comes from a nodata value); with ``zero_masked`` instead, masked pixels are 0
    and there is no alpha band (a JPEG pyramid of a 0/255 mask: what flattening on black
    gives, without libvips' float flatten); when masked pixels already come out as 0 (nodata
    0, which the stretch maps to 0) no mask is computed at all.
    """
    ds = plan.ds
    dtype = np.dtype(ds.dtypes[plan.colour[0] - 1])
    lut = None
    info = np.iinfo(dtype) if dtype.kind in "ui" else None
    imin = int(info.min) if info is not None else 0
    if stretch is not None and info is not None and dtype.itemsize <= 2:
        lut = stretch_to_uint8(np.arange(info.min, info.max + 1, dtype=np.float64), *stretch)
    nb = len(plan.colour) + (1 if alpha and not zero_masked else 0)
    nodata_mask = plan.alpha is None and not plan.warped and _nodata_mask_only(ds, plan.colour)
    nodata = ds.nodata
    if (alpha and zero_masked and nodata_mask and nodata == 0 and info is not None
            and (stretch is None or (lut is not None and lut[-imin] == 0))):
        alpha = False  # masked pixels are 0 already: flattening on black changes nothing
    opj = open_strips(src, ds) if not plan.warped and (not alpha or nodata_mask) else None
    if opj is not None:
        bh = strip_rows(plan.width)
        windows = plan_windows(plan.width, plan.height, bh, 1, budget=0)
    else:
        bh = ds.block_shapes[plan.colour[0] - 1][0] if not plan.warped else 256
        windows = plan_windows(plan.width, plan.height, bh,
                               len(plan.colour) * dtype.itemsize + (1 if alpha else 0))
    # a block cache of a few windows: decoded blocks are read once, and GDAL's default keeps
    # them (up to GDAL_CACHEMAX) long after libvips has tiled them
    biggest = max(n for _, n in windows) * plan.width * len(plan.colour) * dtype.itemsize
    cache_mb = max(64, -(-3 * biggest // 2**20)) if opj is None else 64
    with contextlib.ExitStack() as stack:
        if opj is not None:
            stack.enter_context(opj)
        stack.enter_context(rasterio.Env(GDAL_NUM_THREADS="ALL_CPUS", GDAL_CACHEMAX=cache_mb))
        stack.enter_context(quiet_gdal())
        for r0, nr in windows:
            win = rasterio.windows.Window(0, r0, plan.width, nr)
            m: npt.NDArray[np.uint8] | None = None
            try:
                if opj is not None:
                    a = opj.read(plan.colour, r0, nr, dtype)
                else:
                    a = ds.read(plan.colour, window=win)
                if alpha and nodata_mask and opj is not None:
                    m = np.where((a != nodata).any(axis=0), 255, 0).astype(np.uint8)
                elif alpha:
                    m = ds.dataset_mask(window=win)
            except (rasterio.errors.RasterioError, OSError) as exc:
                raise _read_error(src, exc) from exc
            if lut is not None:
                a = lut[a.astype(np.int64) - imin if dtype.kind == "i" else a]
            elif stretch is not None:
                if m is not None and a.dtype.kind == "f":
                    m = np.where(np.isfinite(a).all(axis=0), m, 0).astype(np.uint8)
                a = stretch_to_uint8(a, *stretch)
            if nb == 1 and m is None:
                yield a.reshape(nr, plan.width, 1)  # (1, rows, width): already contiguous
                continue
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
        self._queue: queue.Queue[_Item] = queue.Queue(maxsize=_QUEUE_DEPTH)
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

    def _put(self, item: _Item) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _read(self) -> None:
        done, adler = 0, 1
        try:
            if not self._put(_png_chunk(b"IDAT", b"\x78\x01")):  # the zlib header
                return
            for px in self._strips:
                if self._stop.is_set():
                    return
                nr = px.shape[0]
                if px.shape[1:] != (self.width, self.bands) or done + nr > self.height:
                    raise RuntimeError(f"strip of shape {px.shape} at row {done}")
                done += nr
                data = stored_deflate(px, done == self.height)
                adler = _adler32(px, adler)
                del px
                view = data.data.cast("B")
                tail = struct.pack(">I", adler) if done == self.height else b""
                for i in range(0, len(view), _IDAT_BYTES):
                    part = view[i:i + _IDAT_BYTES]
                    last = i + _IDAT_BYTES >= len(view)
                    body: list[bytes | memoryview] = [part, tail] if last and tail else [part]
                    crc = zlib.crc32(b"IDAT")
                    for b in body:
                        crc = zlib.crc32(b, crc)
                    size = sum(len(b) for b in body)
                    if not self._put([struct.pack(">I", size) + b"IDAT", *body,
                                      struct.pack(">I", crc)]):
                        return
                del data, view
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
                for buf in [item] if isinstance(item, bytes) else item:
                    view, off = memoryview(buf).cast("B"), 0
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
    is replaced by up to 9 full-resolution blocks on a 3 x 3 grid (every 4th pixel of each),
    of a single-tile codestream decoded by one OpenJPEG codec (:mod:`.openjpeg`).
    """
    if ds.driver != "JP2OpenJPEG":
        return percentile_limits(ds, colour)
    bh, bw = ds.block_shapes[colour[0] - 1]
    bh, bw = min(bh, 1024, ds.height), min(bw, 1024, ds.width)
    blocks = [(min(ds.height - bh, int(fy * ds.height) // bh * bh),
               min(ds.width - bw, int(fx * ds.width) // bw * bw))
              for fy in (0.1, 0.5, 0.9) for fx in (0.1, 0.5, 0.9)]
    vals: list[npt.NDArray[np.float64]] = []
    opj = open_strips(Path(ds.name), ds) if ds.nodata is None and all(
        ds.mask_flag_enums[b - 1] == [MaskFlags.all_valid] for b in colour) else None
    if opj is not None:  # the same pixels, without GDAL's per-block codec
        with opj:
            for r0, c0 in blocks:
                a = opj.read(colour, r0, bh, ds.dtypes[colour[0] - 1], c0, bw)[:, ::4, ::4]
                vals.append(a.reshape(-1).astype(np.float64))
    else:  # codestream tiles decoded on all cores: one dataset handle per thread
        def _part(part: list[tuple[int, int]]) -> list[npt.NDArray[np.float64]]:
            with quiet_gdal(), rasterio.open(ds.name) as h:
                return [np.ma.compressed(h.read(colour, window=rasterio.windows.Window(
                    c0, r0, bw, bh), masked=True)[:, ::4, ::4]).astype(np.float64)
                    for r0, c0 in part]

        n = max(1, min(len(blocks), os.cpu_count() or 1))
        with ThreadPoolExecutor(n) as pool:
            for got in pool.map(_part, [blocks[i::n] for i in range(n)]):
                vals.extend(got)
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
        except (rasterio.errors.RasterioError, OSError) as exc:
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


_LABEL_BYTES = 256 * 1024  # an attached PDS3 label is read from at most this many bytes


def _pds_value(text: str, key: str) -> str | None:
    m = re.search(rf"^\s*{re.escape(key)}\s*=\s*(.+?)\s*$", text, re.MULTILINE)
    return m.group(1) if m else None


def _pds_raw_layout(src: Path, ds: Any) -> tuple[int, str, bool] | None:
    """``(offset, libvips format, big_endian)`` of a one-band PDS3 image stored as plain
    lines in ``src`` itself (attached label, no line prefix/suffix), or None.

    From the label: ``^IMAGE`` (a record number, times ``RECORD_BYTES``, or ``n <BYTES>``),
    ``SAMPLE_BITS`` 8/16 and ``SAMPLE_TYPE`` (MSB unless it says LSB); then checked against
    GDAL's own reading of the first, middle and last lines, so any layout this does not
    understand falls back to reading through GDAL.
    """
    if (ds.driver != "PDS" or ds.count != 1 or ds.dtypes[0] not in ("uint8", "uint16")
            or Path(ds.files[0]).resolve() != src.resolve()):
        return None
    try:
        with open(src, "rb") as f:
            head = f.read(_LABEL_BYTES).decode("latin-1")
        size = src.stat().st_size
    except OSError:
        return None
    end = re.search(r"^\s*END\s*$", head, re.MULTILINE)
    if not head.lstrip().startswith(("PDS_VERSION_ID", "ODL_VERSION_ID")) or end is None:
        return None
    label = re.sub(r"/\*.*?\*/", "", head[:end.start()])
    obj = re.search(r"^\s*OBJECT\s*=\s*IMAGE\s*$(.*?)^\s*END_OBJECT\s*=\s*IMAGE\s*$",
                    label, re.MULTILINE | re.DOTALL)
    ptr, rec = _pds_value(label, "^IMAGE"), _pds_value(label, "RECORD_BYTES")
    if obj is None or ptr is None:
        return None
    img = obj.group(1)
    bits, stype = _pds_value(img, "SAMPLE_BITS"), (_pds_value(img, "SAMPLE_TYPE") or "")
    if any(int(_pds_value(img, k) or "0") != 0 for k in ("LINE_PREFIX_BYTES",
                                                          "LINE_SUFFIX_BYTES")):
        return None
    if (_pds_value(img, "BANDS") or "1") != "1" or bits not in ("8", "16"):
        return None
    m = re.fullmatch(r"(\d+)\s*(<BYTES>)?", ptr)
    if m is None:
        return None  # a detached ("FILE", n) pointer: read through GDAL
    if m.group(2):
        offset = int(m.group(1)) - 1
    elif rec is not None and rec.isdigit():
        offset = (int(m.group(1)) - 1) * int(rec)
    else:
        return None
    item = int(bits) // 8
    big = "LSB" not in stype.upper() and "PC_" not in stype.upper() and item == 2
    if (item == 1) != (ds.dtypes[0] == "uint8") or offset + ds.width * ds.height * item > size:
        return None
    dt = np.dtype(">u2" if big else "<u2") if item == 2 else np.dtype(np.uint8)
    try:
        for row in sorted({0, ds.height // 2, ds.height - 1}):
            gdal = ds.read(1, window=rasterio.windows.Window(0, row, ds.width, 1))[0]
            raw = np.fromfile(src, dt, ds.width, offset=offset + row * ds.width * item)
            if not np.array_equal(gdal, raw):
                return None
    except (rasterio.errors.RasterioError, OSError, ValueError):
        return None
    return offset, "uchar" if item == 1 else "ushort", big


class _MappedTrim:
    """Keep the resident pages of libvips' mapping of a raw file bounded.

    libvips maps a raw file whole (``rawload``); pages it has read stay resident (and count
    as the process's memory) until unmapped.  The pages more than ``margin`` bytes behind the
    rows every pipeline reading the file has reached are dropped (``madvise(MADV_DONTNEED)``:
    the mapping is read-only and file-backed, so a page touched again is simply read back
    from the page cache).  :meth:`update` takes one pipeline's dzsave progress (0..1) of the
    pixels of every pyramid level (the rows read are ``min(1, fraction * ahead)`` of the
    image, ``ahead`` the pyramid's pixels over the full-resolution level's, about 4/3);
    :meth:`reached` takes the fraction of the rows read by pipeline ``key`` of ``parts``
    pipelines, and trims behind the slowest once all have reported.
    """

    def __init__(self, path: Path, offset: int, nbytes: int, ahead: float = 1.0,
                 margin: int = 16 * 2**20, step: int = 16 * 2**20, parts: int = 1) -> None:
        self.path, self.offset, self.nbytes = str(path.resolve()), offset, nbytes
        self.ahead, self.margin, self.step, self.done = ahead, margin, step, 0
        self.parts = parts
        self._reached: dict[int, float] = {}
        self._lock = threading.Lock()
        self._maps: list[tuple[int, int, int]] | None = None
        self._madvise: Any = None

    def _mappings(self) -> list[tuple[int, int, int]]:
        """(start, end, file offset) of this file's mappings in this process."""
        out = []
        with contextlib.suppress(OSError), open("/proc/self/maps", encoding="utf-8",
                                                errors="replace") as f:
            for line in f:
                parts = line.split(maxsplit=5)
                if len(parts) == 6 and parts[5].strip() == self.path:
                    a, b = (int(x, 16) for x in parts[0].split("-"))
                    out.append((a, b, int(parts[2], 16)))
        return out

    def update(self, fraction: float) -> None:
        self._trim(min(1.0, fraction * self.ahead))

    def reached(self, key: int, rows_fraction: float) -> None:
        with self._lock:
            self._reached[key] = max(self._reached.get(key, 0.0), rows_fraction)
            if len(self._reached) < self.parts:
                return
            done = min(self._reached.values())
        self._trim(min(1.0, done))

    def _trim(self, read: float) -> None:
        with self._lock:
            upto = self.offset + int(read * self.nbytes) - self.margin
            if upto - self.done < self.step:
                return
            if self._maps is None:
                self._maps = self._mappings()
                try:
                    libc = ctypes.CDLL(None, use_errno=True)
                    self._madvise = libc.madvise
                    self._madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
                except (OSError, AttributeError):
                    self._maps = []
            page = mmap.PAGESIZE
            for start, end, foff in self._maps:
                a = start + max(0, self.done - foff)
                b = min(end, start + max(0, upto - foff))
                a, b = a // page * page, b // page * page
                if b > a:
                    self._madvise(a, b - a, 4)  # MADV_DONTNEED
            self.done = upto


VIPS_TIFF_CODECS = frozenset({"none", "lzw", "deflate", "packbits", "jpeg"})
"""TIFF compressions the libtiff inside libvips (pyvips-binary) decodes.  It has no ZSTD,
WebP or LERC: a *stripped* ZSTD file fails, but a *tiled* one reads as black without an
error, so the compression is checked by name, not by trying."""


def _vips_reads(src: Path, compression: str | None) -> bool:
    """Whether libvips decodes the TIFF ``src`` (compressed with ``compression``, GDAL's
    name): a compression it has (:data:`VIPS_TIFF_CODECS`), then its first pixels read at
    random access (the header and one tile or strip), which fails for tiled separate planes
    (``INTERLEAVE=BAND``, as many products are written).  GDAL reads all of these."""
    if (compression or "none").lower() not in VIPS_TIFF_CODECS:
        return False
    try:
        im = pyvips.Image.new_from_file(str(src), fail_on="error")
        im.crop(0, 0, min(im.width, 8), min(im.height, 8)).avg()
    except pyvips.Error:
        return False
    return True


def _vips_direct(src: Path, plan: _Plan, jpeg: bool = False, copies: int = 1
                 ) -> tuple[list[pyvips.Image], dict[str, Any], _MappedTrim | None] | None:
    """The source straight into libvips (8/16-bit GeoTIFF, or one-band PDS3 raw lines, in
    the site grid), or None: ``copies`` independent pipelines of the same pixels (each its own
    sequential read of the file, so they can run side by side).  A raw PDS3 image is mapped by
    libvips (``rawload``), with a :class:`_MappedTrim` to keep its resident pages bounded.
    For ``jpeg`` tiles a nodata value of 0 needs no alpha band (flattening on black gives the
    same pixels)."""
    ds = plan.ds
    dtype = ds.dtypes[plan.colour[0] - 1]
    if plan.warped or ds.driver not in ("GTiff", "PDS") or dtype not in ("uint8", "uint16"):
        return None
    if any(c == ColorInterp.palette for c in ds.colorinterp):
        return None
    if ds.driver == "GTiff" and not _vips_reads(
            src, None if ds.compression is None else ds.compression.name):
        return None  # what libvips' libtiff cannot read goes through GDAL, which reads it all
    layout = None
    if ds.driver == "PDS":
        layout = _pds_raw_layout(src, ds)
        if layout is None:
            return None
    trim = None
    extra: dict[str, Any] = {}
    limits: tuple[float, float] | None = None
    out: list[pyvips.Image] = []
    for k in range(copies):
        try:
            if layout is not None:
                offset, vfmt, big = layout
                im = pyvips.Image.rawload(str(src), ds.width, ds.height, 1, offset=offset,
                                          format=vfmt, interpretation="b-w")
                if big:
                    im = im.byteswap()
                if trim is None:
                    trim = _MappedTrim(src, offset, ds.width * ds.height
                                       * (1 if vfmt == "uchar" else 2), parts=copies)
            else:  # libvips caches loads: a second sequential reader needs its own
                im = pyvips.Image.new_from_file(str(src), access="sequential", fail_on="error",
                                                **({"revalidate": True} if k else {}))
        except pyvips.Error:
            return None
        if (im.width, im.height, im.bands) != (ds.width, ds.height, ds.count):
            return None
        if plan.colour == list(range(1, im.bands + 1)):
            colour = im  # all bands are colour: no band extraction in the pipeline
        else:
            colour = im[plan.colour[0] - 1]
            if len(plan.colour) > 1:
                colour = colour.bandjoin([im[b - 1] for b in plan.colour[1:]])
        alpha = im[plan.alpha - 1] if plan.alpha is not None else None
        if ds.nodata is not None and alpha is None and not (jpeg and ds.nodata == 0):
            nod = (colour == ds.nodata)
            nod = nod.bandand() if nod.bands > 1 else nod
            alpha = nod.ifthenelse(0, 255).cast("uchar")
        if dtype == "uint16":
            if limits is None:
                limits = percentile_limits(ds, plan.colour)
            lo, hi = limits
            scale = 255.0 / (hi - lo)
            colour = ((colour - lo) * scale + 0.5).cast("uchar")
            if alpha is not None and alpha.format != "uchar":
                alpha = (alpha > 0).ifthenelse(255, 0).cast("uchar")
            extra["stretch"] = [lo, hi]
        interp = "srgb" if colour.bands == 3 else "b-w"
        res = colour if alpha is None else colour.bandjoin(alpha)
        out.append(res.copy(interpretation=interp))
    return out, extra, trim


def _finish_bands(im: pyvips.Image, fmt: str) -> pyvips.Image:
    """JPEG: no alpha (flattened on black).  WebP/PNG keep an alpha band only if the image has
    one: an opaque image is tiled without alpha (alpha costs WebP ~50% more encoding time) and
    only its edge tiles get one afterwards (:func:`_clear_padding`)."""
    has_alpha = im.bands in (2, 4)
    if fmt == "jpeg" and has_alpha:
        return im.flatten(background=[0] * (im.bands - 1)).cast("uchar")
    return im


def _clear_padding(root: Path, width: int, height: int, tile_size: int, zmax: int, fmt: str,
                   quality: int | None, effort: int = WEBP_EFFORT) -> None:
    """Give the edge tiles of an opaque pyramid an alpha band: 0 past the image edge.

    Only the last tile column and row of each level are re-encoded (a few hundred tiles for
    the paper's map); PNG is lossless, WebP re-encoded once at the same quality.
    """
    ext, q0 = FORMATS[fmt]
    q = quality if quality is not None else q0
    opts: dict[str, Any] = {"Q": q, "effort": effort} if fmt == "webp" else {}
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


def half_level(im: pyvips.Image) -> pyvips.Image:
    """The next pyramid level of 8-bit ``im`` exactly as ``dzsave`` (google layout, black
    background) makes it from 2 x 2 blocks: without alpha their mean rounded half up
    (``(a + b + c + d + 2) >> 2``); with an alpha band (the last of 2 or 4) premultiplied,
    colour ``sum(v * alpha) // sum(alpha)`` (0 where all four are transparent) and alpha
    ``sum(alpha) >> 2``.  An odd last column or row is averaged with the black (transparent)
    canvas dzsave places the image on.  Float means of two are exact, and the quotient of
    sums below 2**18 floors correctly in float, so the float chain is exact.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.array([[0, 1, 2], [1, 1, 255]], np.uint8)
    >>> half_level(pyvips.Image.new_from_array(a).cast("uchar")).numpy().tolist()
    [[1, 64]]
    """
    w, h = im.width, im.height
    if w % 2 or h % 2:
        im = im.embed(0, 0, w + w % 2, h + h % 2)
    f = im.cast("float")
    if not im.hasalpha():
        return (f.shrinkh(2).shrinkv(2) + 0.5).cast("uchar")
    n = im.bands - 1
    alpha = f[n]
    mean_alpha = alpha.shrinkh(2).shrinkv(2)
    colour = (f[0] if n == 1 else f.extract_band(0, n=n)) * alpha
    colour = colour.shrinkh(2).shrinkv(2) / mean_alpha  # x / 0 is 0 in libvips
    return colour.cast("uchar").bandjoin(mean_alpha.cast("uchar")).copy(
        interpretation=im.interpretation)


def _canvas_rows(width: int, height: int, tile_size: int, one: bool) -> int:
    """Rows of the canvas dzsave's google layout evaluates (its progress counts these):
    the image's rows rounded up to whole tiles, times ``2**n`` for a pyramid of ``n``
    levels below it (one tile at the top).

    Examples
    --------
    >>> _canvas_rows(1000, 600, 256, True), _canvas_rows(1000, 600, 256, False)
    (768, 1024)
    """
    if one:
        return -(-height // tile_size) * tile_size
    n = 0
    while width > tile_size or height > tile_size:
        width, height, n = (width + 1) // 2, (height + 1) // 2, n + 1
    return -(-height // tile_size) * tile_size << n


class _Cut:
    """One dzsave pipeline of a build: ``im`` tiled into ``out`` to ``depth`` (``one``: that
    level only; ``onetile``: its pyramid down to one tile), ``weight`` its share of the work,
    ``on_rows`` told the fraction of the source rows it has read."""

    def __init__(self, im: pyvips.Image, out: Path, depth: str, weight: float,
                 on_rows: Callable[[float], None] | None = None) -> None:
        self.im, self.out, self.depth, self.weight, self.on_rows = im, out, depth, weight, on_rows


def _dzsave_args(fmt: str, quality: int | None, tile_size: int, bands: int, depth: str,
                 effort: int) -> dict[str, Any]:
    """dzsave's options: google layout, no overlap, black background, every tile written.

    JPEG tiles are asked for by ``Q`` alone: libvips then encodes each tile straight from its
    strip buffer (its "direct" JPEG path) instead of building an image and a ``jpegsave``
    operation per tile, the same bytes as ``suffix=".jpg[Q=q]"`` at about 60 % of the CPU.
    """
    ext, q0 = FORMATS[fmt]
    q = quality if quality is not None else q0
    args: dict[str, Any] = {"layout": "google", "tile_size": tile_size, "overlap": 0,
                            "depth": depth, "background": [0] * bands, "skip_blanks": -1,
                            "keep": "none"}
    if fmt == "jpeg" and q is not None:
        args["Q"] = q
        return args
    opts = [f"Q={q}"] if q is not None else []
    if fmt == "webp":
        opts.append(f"effort={effort}")
    args["suffix"] = f".{ext}" + (f"[{','.join(opts)}]" if opts else "")
    return args


def _dzsave(cuts: list[_Cut], fmt: str, quality: int | None, tile_size: int,
            guard: InterruptGuard, desc: str, progress: bool,
            on_progress: Callable[[float], None] | None, effort: int = WEBP_EFFORT) -> None:
    """Run the ``cuts`` side by side (the first in this thread, the others in threads of
    their own; libvips runs without the GIL), so both cores are busy when one pipeline's
    serial parts (its strip shrink, the tile queue) would leave one idle.  The progress bar
    and ``on_progress`` follow the weighted progress of all, from this thread; Ctrl-C, an
    error in a callback or a failed pipeline stops them all."""
    bar = tqdm(total=100, unit="%", desc=desc, disable=not progress, leave=False)
    total = sum(c.weight for c in cuts) or 1.0
    done = [0.0] * len(cuts)
    errors: list[BaseException | None] = [None] * len(cuts)
    stop = threading.Event()
    state = {"last": 0}

    def report() -> None:
        frac = sum(d * c.weight for d, c in zip(done, cuts, strict=True)) / total
        pct = int(100 * frac)
        if pct > state["last"]:
            bar.update(pct - state["last"])
            state["last"] = pct
        if on_progress is not None:
            on_progress(frac)

    def make_eval(i: int, cut: _Cut, rows: float) -> Callable[[pyvips.Image, Any], None]:
        def _eval(image: pyvips.Image, prog: Any) -> None:
            try:
                done[i] = f = int(prog.percent) / 100.0
                if cut.on_rows is not None:
                    cut.on_rows(min(1.0, f * rows))
                if i == 0:
                    report()
            except BaseException as exc:  # re-raised after the kill
                guard.error = exc
            if guard.interrupted or guard.error is not None or stop.is_set():
                image.set_kill(True)
        return _eval

    def run(i: int) -> None:
        cut = cuts[i]
        try:
            args = _dzsave_args(fmt, quality, tile_size, cut.im.bands, cut.depth, effort)
            rows = _canvas_rows(cut.im.width, cut.im.height, tile_size,
                                cut.depth == "one") / cut.im.height
            cut.im.set_progress(True)
            cut.im.signal_connect("eval", make_eval(i, cut, rows))
            cut.im.dzsave(str(cut.out), **args)
            done[i] = 1.0
            if cut.on_rows is not None:
                cut.on_rows(1.0)
        except BaseException as exc:
            errors[i] = exc
            stop.set()

    threads = [threading.Thread(target=run, args=(i,), name=f"rovermap-dzsave-{i}",
                                daemon=True) for i in range(1, len(cuts))]
    try:
        for t in threads:
            t.start()
        run(0)
        for t in threads:
            while t.is_alive():  # a timeout keeps Ctrl-C deliverable to this thread
                t.join(timeout=0.2)
                if guard.interrupted:
                    stop.set()
        report()
    finally:
        stop.set()
        for t in threads:
            t.join()
        bar.close()
    guard.reraise()
    for exc in errors:
        if isinstance(exc, pyvips.Error):
            raise exc
    for exc in errors:
        if exc is not None:
            raise exc


def _cuts(images: list[pyvips.Image], gdir: Path, tile_size: int,
          trim: _MappedTrim | None) -> tuple[list[_Cut], list[tuple[Path, int]]]:
    """The dzsave pipelines for ``images`` (1 or 2 copies of the same pixels) and, per
    output folder, the zoom of its level 0.

    With two copies and more than one level: the full-resolution level alone (``depth=one``:
    dzsave's canvas is the image rounded up to whole tiles, not the ``tile * 2**Z`` square
    of a google pyramid, so nothing outside the image is shrunk) beside the pyramid of the
    next level (:func:`half_level`, exactly dzsave's own 2 x 2 shrink), the second in its own
    thread: the same tiles as one ``dzsave``, both cores busy.
    """
    im = images[0]
    zmax = max_zoom_for(im.width, im.height, tile_size)
    if len(images) < 2 or zmax == 0:
        if trim is not None:
            trim.parts = 1
        on_rows = (lambda f: trim.reached(0, f)) if trim is not None else None
        return [_Cut(im, gdir / "a", "onetile", 1.0, on_rows)], [(gdir / "a", 0)]
    tail = half_level(images[1])
    full_px = im.width * im.height
    tail_px = sum(math.prod(level_shape(im.width, im.height, zmax, z)) for z in range(zmax))
    cuts = [_Cut(im, gdir / "full", "one", full_px,
                 (lambda f: trim.reached(0, f)) if trim is not None else None),
            _Cut(tail, gdir / "tail", "onetile", tail_px,
                 (lambda f: trim.reached(1, f)) if trim is not None else None)]
    return cuts, [(gdir / "full", zmax), (gdir / "tail", 0)]


def _remap(outputs: list[tuple[Path, int]], out: Path, ext: str, zmax: int) -> None:
    """Rename dzsave's ``z/y/x.ext`` (google layout) to ``z/x/y.ext``: each output folder's
    level ``l`` is zoom ``l + base`` (``base``: the zoom of its level 0)."""
    found: list[int] = []
    plan: list[tuple[Path, int]] = []
    for gdir, base in outputs:
        for d in os.scandir(gdir):
            if d.name.isdigit():
                found.append(int(d.name) + base)
                plan.append((Path(d.path), int(d.name) + base))
    if sorted(found) != list(range(zmax + 1)):
        raise RuntimeError(f"dzsave wrote levels {sorted(found)}, expected 0..{zmax}")
    for zsrc, z in plan:
        zdst = out / str(z)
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
    for gdir, _ in outputs:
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
    effort = WEBP_EFFORT if opts.effort is None else opts.effort
    dem_style, progress = opts.dem_style, opts.progress
    extra: dict[str, Any] = {}
    feed: _PngFeed | None = None
    trim: _MappedTrim | None = None
    gdir = tmp / "_google"
    try:
        if kind == "dem":
            dem_path = dem_tmp if dem_tmp is not None else tmp / "_dem.tif"
            zmin, zmax = _copy_dem(plan, src, dem_path, progress)
            nb = 2 if dem_style == "hillshade" else 4
            feed = _PngFeed(plan.width, plan.height, nb,
                            dem_strips(dem_path, dem_style, zmin, zmax, plan.resolution),
                            f"rendering {dem_style}", progress)
            images = [feed.image().copy(interpretation="srgb" if nb == 4 else "b-w")]
            extra["_dem"] = {"min": zmin, "max": zmax}
        else:
            got = _vips_direct(src, plan, fmt == "jpeg", copies=2)
            if got is None:
                feed, im, extra = _stream_source(plan, src, progress, fmt == "jpeg")
                images = [im]
            else:
                images, extra, trim = got
        images = [_finish_bands(im, fmt) for im in images]
        im_bands = images[0].bands
        zmax = max_zoom_for(plan.width, plan.height, tile_size)
        gdir.mkdir()
        cuts, outputs = _cuts(images, gdir, tile_size, trim)
        del images
        with InterruptGuard() as guard, early_writeback(tmp):
            try:
                _dzsave(cuts, fmt, quality, tile_size, guard, f"tiling {src.name}", progress,
                        opts.on_progress, effort)
            except pyvips.Error:
                if feed is not None:
                    feed.reraise()  # the reader's error (truncated file, ...) comes first
                raise
        del cuts
    finally:
        if feed is not None:
            feed.close()
    if feed is not None:
        feed.reraise()
    if kind == "dem" and dem_tmp is None:
        (tmp / "_dem.tif").unlink()
    ext = FORMATS[fmt][0]
    _remap(outputs, tmp, ext, zmax)
    shutil.rmtree(gdir)
    if fmt != "jpeg" and im_bands in (1, 3):
        _clear_padding(tmp, plan.width, plan.height, tile_size, zmax, fmt, quality, effort)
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
