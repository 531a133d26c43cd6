"""Full-width row strips of a single-tile JPEG 2000 codestream, decoded by OpenJPEG directly.

GDAL's JP2OpenJPEG driver reads an untiled (single-tile) codestream in 1024 x 1024 blocks,
each decoded by a fresh OpenJPEG codec on one thread (no block parallelism when it uses
decode areas): in the rasterio build rovermap uses that is ~11.5 CPU-s per 100 Mpx of an
8-bit HiRISE-like image, against ~5 CPU-s when one codec, kept open, decodes successive
full-width row areas of the tile (``opj_set_decode_area`` + ``opj_decode``, OpenJPEG >= 2.3)
with its own worker threads (``opj_codec_set_threads``).  :class:`OpenJpegStrips` is that
codec, bound through :mod:`ctypes` to the libopenjp2 GDAL itself loaded (or the system one).
It decodes the pixels only; georeferencing, nodata and band roles still come from GDAL.

:func:`open_strips` returns None (and the caller reads through GDAL) whenever this is not a
plain case: no library, a tiled codestream (GDAL already decodes its tiles in parallel),
subsampled or > 16-bit components, a component count other than the dataset's bands.

OpenJPEG keeps the compressed tile in memory (about the file size) for as long as it is open,
as GDAL does; decoding working memory is about 20 bytes per pixel of the strip.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import threading
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["OPJ_BYTES_PER_PX", "OpenJpegStrips", "open_strips", "strip_rows"]

OPJ_BYTES_PER_PX = 20
"""OpenJPEG working memory per decoded pixel of a strip (measured: ~19.4 bytes, 8-bit)."""

_JP2_MAGIC = b"\x00\x00\x00\x0cjP  \r\n\x87\n"
_J2K_MAGIC = b"\xff\x4f\xff\x51"
_CODEC_J2K, _CODEC_JP2 = 0, 2


_U32 = ctypes.c_uint32


class _Comp(ctypes.Structure):  # opj_image_comp_t
    _fields_ = [("dx", _U32), ("dy", _U32), ("w", _U32), ("h", _U32), ("x0", _U32),
                ("y0", _U32), ("prec", _U32), ("bpp", _U32), ("sgnd", _U32),
                ("resno_decoded", _U32), ("factor", _U32),
                ("data", ctypes.POINTER(ctypes.c_int32)), ("alpha", ctypes.c_uint16)]


class _Image(ctypes.Structure):  # opj_image_t
    _fields_ = [("x0", _U32), ("y0", _U32), ("x1", _U32), ("y1", _U32), ("numcomps", _U32),
                ("color_space", ctypes.c_int), ("comps", ctypes.POINTER(_Comp)),
                ("icc_profile_buf", ctypes.c_void_p), ("icc_profile_len", _U32)]


_MSG = ctypes.CFUNCTYPE(None, ctypes.c_char_p, ctypes.c_void_p)
_lib_lock = threading.Lock()
_lib_cache: list[Any] = []


def _loaded_openjp2() -> str | None:
    """The libopenjp2 already mapped into this process (GDAL's), from /proc/self/maps."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as f:
            for line in f:
                path = line.rsplit(" ", 1)[-1].strip()
                if "libopenjp2" in os.path.basename(path) and os.path.exists(path):
                    return path
    except OSError:
        pass
    return None


def _library() -> Any | None:
    """libopenjp2 through ctypes (GDAL's copy first, then the system's), or None."""
    with _lib_lock:
        if _lib_cache:
            return _lib_cache[0]
        lib = None
        for name in (_loaded_openjp2(), ctypes.util.find_library("openjp2")):
            if not name:
                continue
            try:
                cand = ctypes.CDLL(name)
                _declare(cand)
            except (OSError, AttributeError):
                continue
            lib = cand
            break
        _lib_cache.append(lib)
        return lib


def _declare(lib: Any) -> None:
    vp, i = ctypes.c_void_p, ctypes.c_int
    img_p = ctypes.POINTER(_Image)
    for name, res, args in [
            ("opj_create_decompress", vp, [i]),
            ("opj_set_default_decoder_parameters", None, [vp]),
            ("opj_setup_decoder", i, [vp, vp]),
            ("opj_codec_set_threads", i, [vp, i]),
            ("opj_set_error_handler", i, [vp, _MSG, vp]),
            ("opj_stream_create_default_file_stream", vp, [ctypes.c_char_p, i]),
            ("opj_read_header", i, [vp, vp, ctypes.POINTER(img_p)]),
            ("opj_get_cstr_info", vp, [vp]),
            ("opj_destroy_cstr_info", None, [ctypes.POINTER(vp)]),
            ("opj_set_decode_area", i, [vp, img_p, i, i, i, i]),
            ("opj_decode", i, [vp, vp, img_p]),
            ("opj_image_destroy", None, [img_p]),
            ("opj_stream_destroy", None, [vp]),
            ("opj_destroy_codec", None, [vp])]:
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args


def strip_rows(width: int, budget: int = 128 * 2**20, align: int = 256) -> int:
    """Rows per strip: a multiple of ``align`` with ``rows * width * OPJ_BYTES_PER_PX <=
    budget`` (at least ``align``), so OpenJPEG's working memory stays about ``budget``.

    Examples
    --------
    >>> strip_rows(6843), strip_rows(21638), strip_rows(60763)
    (768, 256, 256)
    """
    return max(1, budget // (align * max(1, width) * OPJ_BYTES_PER_PX)) * align


class OpenJpegStrips:
    """One OpenJPEG codec over a single-tile codestream, decoding row strips on demand.

    :meth:`read` returns ``(bands, rows, width)`` pixels of row window ``[row0, row0 + rows)``
    in ``dtype``.  Raises :class:`OSError` when OpenJPEG fails (truncated or corrupt data),
    with its messages.  Not thread-safe: one reader per thread.
    """

    def __init__(self, lib: Any, path: Path, threads: int) -> None:
        self._lib, self._path = lib, path
        self.errors: list[str] = []
        self._codec = self._stream = None
        self._img = ctypes.POINTER(_Image)()
        self._on_error = _MSG(lambda msg, _data: self.errors.append(
            msg.decode("utf-8", "replace").strip()))
        with open(path, "rb") as f:
            head = f.read(12)
        fmt = _CODEC_JP2 if head == _JP2_MAGIC else _CODEC_J2K if head[:4] == _J2K_MAGIC \
            else None
        if fmt is None:
            raise OSError(f"{path}: not a JPEG 2000 file")
        self._codec = lib.opj_create_decompress(fmt)
        if not self._codec:
            raise OSError("OpenJPEG: cannot create a decoder")
        lib.opj_set_error_handler(self._codec, self._on_error, None)
        params = ctypes.create_string_buffer(1 << 16)  # opj_dparameters_t is ~ 8.5 kB
        lib.opj_set_default_decoder_parameters(params)
        if not lib.opj_setup_decoder(self._codec, params):
            self._fail("setting up the decoder")
        if threads > 1:
            lib.opj_codec_set_threads(self._codec, int(threads))
        self._stream = lib.opj_stream_create_default_file_stream(str(path).encode(), 1)
        if not self._stream:
            raise OSError(f"{path}: cannot open")
        if not lib.opj_read_header(self._stream, self._codec, ctypes.byref(self._img)):
            self._fail("reading the header")
        im = self._img.contents
        self.width, self.height, self.bands = im.x1 - im.x0, im.y1 - im.y0, im.numcomps
        comps = [im.comps[k] for k in range(im.numcomps)]
        self.uniform = all(c.dx == 1 and c.dy == 1 and c.w == self.width and
                           c.h == self.height for c in comps)
        self.prec = max(c.prec for c in comps)
        self.signed = any(c.sgnd for c in comps)
        info = lib.opj_get_cstr_info(self._codec)
        tiles = 0
        if info:
            head_u32 = ctypes.cast(info, ctypes.POINTER(ctypes.c_uint32))
            tiles = head_u32[4] * head_u32[5]  # tw * th (after tx0, ty0, tdx, tdy)
            ptr = ctypes.c_void_p(info)
            lib.opj_destroy_cstr_info(ctypes.byref(ptr))
        self.single_tile = tiles == 1
        self._x0, self._y0 = im.x0, im.y0

    def _fail(self, what: str) -> None:
        detail = "; ".join(dict.fromkeys(self.errors)) or "no detail"
        raise OSError(f"{self._path}: OpenJPEG failed {what}: {detail[:300]}")

    def read(self, bands: list[int], row0: int, rows: int, dtype: npt.DTypeLike,
             col0: int = 0, cols: int | None = None) -> npt.NDArray[Any]:
        """Pixels of the 1-based ``bands`` in rows ``row0 .. row0 + rows - 1`` and columns
        ``col0 .. col0 + cols - 1`` (default: the full width), ``(bands, rows, cols)``."""
        lib, img = self._lib, self._img
        cols = self.width - col0 if cols is None else cols
        self.errors.clear()
        x0, y0 = self._x0 + col0, self._y0 + row0
        what = f"rows {row0}..{row0 + rows}, columns {col0}..{col0 + cols}"
        if not lib.opj_set_decode_area(self._codec, img, x0, y0, x0 + cols, y0 + rows):
            self._fail(f"setting the decode area of {what}")
        if not lib.opj_decode(self._codec, self._stream, img):
            self._fail(f"decoding {what}")
        out = np.empty((len(bands), rows, cols), dtype)
        im = img.contents
        for k, b in enumerate(bands):
            c = im.comps[b - 1]
            if (c.w, c.h) != (cols, rows) or not c.data:
                self._fail(f"decoding {what} (got {c.w} x {c.h})")
            src = np.ctypeslib.as_array(c.data, shape=(rows, cols))
            np.copyto(out[k], src, casting="unsafe")
        return out

    def close(self) -> None:
        lib = self._lib
        if self._img:
            lib.opj_image_destroy(self._img)
            self._img = ctypes.POINTER(_Image)()
        if self._stream:
            lib.opj_stream_destroy(self._stream)
            self._stream = None
        if self._codec:
            lib.opj_destroy_codec(self._codec)
            self._codec = None

    def __enter__(self) -> OpenJpegStrips:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_strips(path: Path, ds: Any, threads: int | None = None) -> OpenJpegStrips | None:
    """An :class:`OpenJpegStrips` for the JPEG 2000 ``path`` (open as ``ds`` in rasterio), or
    None when GDAL should read it: no libopenjp2, a tiled codestream, subsampled, signed or
    > 16-bit components, or components that are not ``ds``'s bands one to one."""
    if ds.driver != "JP2OpenJPEG" or os.environ.get("ROVERMAP_OPENJPEG", "1") == "0":
        return None
    lib = _library()
    if lib is None:
        return None
    try:
        r = OpenJpegStrips(lib, Path(path), threads or os.cpu_count() or 1)
    except OSError:
        return None
    dtype = np.dtype(ds.dtypes[0])
    ok = (r.single_tile and r.uniform and not r.signed and 1 < r.prec <= 16 and
          (r.width, r.height, r.bands) == (ds.width, ds.height, ds.count) and
          len(set(ds.dtypes)) == 1 and dtype in (np.uint8, np.uint16) and
          (r.prec <= 8) == (dtype == np.uint8))
    if not ok:
        r.close()
        return None
    return r
