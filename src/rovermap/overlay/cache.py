"""Mask source and result cache of the dynamic overlay (paper, section III.C).

**Masks.**  The culler needs every candidate tile's data mask (``alpha > 0``) without fetching
the tile.  :func:`build_masks` precomputes them once per mosaic into ``masks.npz`` beside its
``pyramid.json``: for every tile file present its ``(z, x, y)``, whether it has any data, and
for those with data packed bitmasks (``np.packbits``) of ``tile_size / factor`` cells a side:
``may`` (``alpha > 0``: the tile may show something) and, where it differs, ``sure``
(``alpha == 255``: the tile hides what is below).  With ``factor > 1`` a ``may`` cell is set if
*any* pixel under it may show and a ``sure`` cell if *all* hide (an upper and a lower bound, see
:mod:`.cull`).  ``factor = 1`` is the default: measured on the benchmark's 320 mosaics,
``factor = 4`` halves the files (2.3 -> 1.2 MB) but plans no faster (they resample instead of
slicing) and draws 1-6 % more tiles.  The file is written to a temporary name and renamed.
:class:`MaskStore` loads the files lazily, keeps the most recently used mosaics in an LRU and
rebuilds a file that is missing or older than its pyramid.

**Plans.**  :class:`OverlayCache` keeps one plan per map tile ``(z, x, y)`` together with the
*signature* it was computed for (each candidate mosaic's point, layer, draw order and position).
A plan is served only when the signature still matches, so a stale plan is never returned; and
:meth:`OverlayCache.invalidate_mosaic` drops, when a mosaic is reordered, dragged or added, just
the plans of the map tiles meeting its old or new footprint.
"""

from __future__ import annotations

import json
import math
import os
import re
import struct
import threading
import zipfile
import zlib
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from ..build import atomic_file
from ..errors import InputError, InputNotFoundError, RovermapError
from .cull import BoolArray, binarize, to_bits
from .index import Bounds, MapGrid, PlacedMosaic, check_info, intersects, level_tiles

MASKS_NAME = "masks.npz"
MASKS_FORMAT = 2


def downsample_masks(mask: BoolArray, factor: int) -> tuple[BoolArray, BoolArray]:
    """``(may, sure)``: per ``factor x factor`` block, any pixel valid / all pixels valid.

    Examples
    --------
    >>> m = np.zeros((4, 4), bool); m[:2, :2] = True; m[2, 2] = True
    >>> may, sure = downsample_masks(m, 2)
    >>> may.tolist(), sure.tolist()
    ([[True, False], [False, True]], [[True, False], [False, False]])
    """
    if factor == 1:
        return mask, mask
    n = mask.shape[0]
    if n % factor or mask.shape[1] != n:
        raise InputError(f"mask of shape {mask.shape} cannot be reduced by {factor}")
    b = mask.reshape(n // factor, factor, n // factor, factor)
    return np.asarray(b.any(axis=(1, 3)), bool), np.asarray(b.all(axis=(1, 3)), bool)


def _read_mask(path: Path, info: Mapping[str, Any], z: int, x: int, y: int
               ) -> tuple[BoolArray, BoolArray]:
    """``(alpha > 0, alpha == 255)`` of a tile file: what it may show and what it hides."""
    ts = int(info["tile_size"])
    try:
        with Image.open(path) as im:
            im.load()
            a = np.asarray(im.convert("RGBA") if "A" in im.getbands() or im.mode == "P" else im)
    except OSError as e:
        raise InputError(f"{path}: not a readable tile image ({e})") from e
    if a.shape[:2] != (ts, ts):
        raise InputError(f"{path}: tile is {a.shape[1]}x{a.shape[0]}, pyramid.json says {ts}")
    mask = binarize(a)
    if a.ndim == 2 or a.shape[2] == 3:  # no alpha (JPEG): valid where the image is
        k = 2 ** (int(info["max_zoom"]) - z)
        w = -(-int(info["width"]) // k) - x * ts
        h = -(-int(info["height"]) // k) - y * ts
        mask[max(h, 0):, :] = False
        mask[:, max(w, 0):] = False
        return mask, mask
    return mask, a[..., -1] == 255


def _pyramid_text(pyramid_dir: Path) -> str:
    p = pyramid_dir / "pyramid.json"
    try:
        return p.read_text()
    except FileNotFoundError as e:
        raise InputNotFoundError(f"{p}: no pyramid here (incomplete or missing)") from e


def build_masks(pyramid_dir: str | os.PathLike[str], factor: int = 1) -> Path:
    """Write ``masks.npz`` for the pyramid in ``pyramid_dir`` (module docstring); return it.

    ``may`` comes from ``alpha > 0`` (the tile may show something there), ``sure`` from
    ``alpha == 255`` (it hides what is below; semi-transparent edge pixels do not).

    Keys: ``tiles`` (n, 3) int32 ``z, x, y`` of the tile files present; ``nonempty`` (n,)
    bool; ``may`` (k, ceil(s*s/8)) uint8 packed masks of the k non-empty tiles
    (``s = tile_size / factor``); ``sure_row`` (k,) int32, the row of ``sure`` holding the
    tile's sure mask, -1 when it equals ``may``; ``factor``, ``tile_size``, ``format``;
    ``pyramid`` the pyramid.json text the masks were built from.
    """
    d = Path(pyramid_dir)
    text = _pyramid_text(d)
    try:
        info = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"{d / 'pyramid.json'}: not JSON ({e})") from e
    check_info(info, str(d / "pyramid.json"))
    ts = int(info["tile_size"])
    if factor < 1 or ts % factor:
        raise InputError(f"mask factor {factor} must divide the tile size {ts}")
    tiles: list[tuple[int, int, int]] = []
    nonempty: list[bool] = []
    may: list[np.ndarray] = []
    sure: list[np.ndarray] = []
    sure_row: list[int] = []
    pattern = str(info["path"])
    for z in range(int(info["max_zoom"]) + 1):
        nx, ny = level_tiles(info, z)
        for y in range(ny):
            for x in range(nx):
                p = d / pattern.format(z=z, x=x, y=y)
                if not p.exists():
                    continue
                m, o = _read_mask(p, info, z, x, y)
                tiles.append((z, x, y))
                nonempty.append(bool(m.any()))
                if nonempty[-1]:
                    a = downsample_masks(m, factor)[0]
                    s = downsample_masks(o, factor)[1]
                    may.append(np.packbits(a.ravel()))
                    if np.array_equal(a, s):
                        sure_row.append(-1)
                    else:
                        sure_row.append(len(sure))
                        sure.append(np.packbits(s.ravel()))
    nbytes = -(-(ts // factor) ** 2 // 8)
    out = d / MASKS_NAME
    with atomic_file(out) as tmp:  # keeps the .npz suffix, so numpy adds none
        np.savez_compressed(
            tmp,
            tiles=np.array(tiles, dtype=np.int32).reshape(-1, 3),
            nonempty=np.array(nonempty, dtype=bool),
            may=np.array(may, dtype=np.uint8).reshape(-1, nbytes),
            sure=np.array(sure, dtype=np.uint8).reshape(-1, nbytes),
            sure_row=np.array(sure_row, dtype=np.int32),
            factor=np.int32(factor), tile_size=np.int32(ts), format=np.int32(MASKS_FORMAT),
            pyramid=np.array(text),
        )
    return out


_NPY_HEADER = re.compile(
    r"\{'descr': '([<>|=]?[a-zA-Z]\d*)', 'fortran_order': False, 'shape': \(([\d, ]*)\), \}")


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` file, as ``np.load`` gives them, at a tenth of its cost.

    ``np.load`` goes through :mod:`zipfile` and ``ast.literal_eval`` for every member: about
    3 ms for a ``masks.npz`` of nine small arrays, which made loading the masks the larger half
    of a cold plan's work (``benchmarks/team.py``, cold pass).  This reads the file in one
    call, walks the zip central directory with :mod:`struct`, inflates each member with
    :mod:`zlib` and parses the ``.npy`` header (format 1.0, C order) with one regular
    expression.  Anything else (zip64, other compression, other headers, object arrays) is
    left to ``np.load``.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = Path(d) / "a.npz"
    ...     np.savez_compressed(p, a=np.arange(6).reshape(2, 3), t=np.array("x"))
    ...     got = read_npz(p)
    >>> got["a"].tolist(), str(got["t"])
    ([[0, 1, 2], [3, 4, 5]], 'x')
    """
    data = path.read_bytes()
    try:
        return _parse_npz(data)
    except (ValueError, KeyError, struct.error, zlib.error):
        with np.load(path) as f:
            return {k: f[k] for k in f.files}


def _parse_npz(data: bytes) -> dict[str, np.ndarray]:
    end = data.rfind(b"PK\x05\x06", max(0, len(data) - 65_557))
    if end < 0:
        raise ValueError("no zip end record")
    n, _, cd = struct.unpack_from("<HII", data, end + 10)
    out: dict[str, np.ndarray] = {}
    for _ in range(n):
        if data[cd: cd + 4] != b"PK\x01\x02":
            raise ValueError("bad central directory")
        method, = struct.unpack_from("<H", data, cd + 10)
        csize, usize, nlen, xlen, clen = struct.unpack_from("<IIHHH", data, cd + 20)
        off, = struct.unpack_from("<I", data, cd + 42)
        name = data[cd + 46: cd + 46 + nlen].decode()
        cd += 46 + nlen + xlen + clen
        if data[off: off + 4] != b"PK\x03\x04" or 0xFFFFFFFF in (csize, usize, off):
            raise ValueError("zip64 or bad local header")
        lnlen, lxlen = struct.unpack_from("<HH", data, off + 26)
        start = off + 30 + lnlen + lxlen
        raw = data[start: start + csize]
        if method == 8:
            raw = zlib.decompress(raw, -15)
        elif method != 0:
            raise ValueError(f"zip method {method}")
        if len(raw) != usize or raw[:8] != b"\x93NUMPY\x01\x00" or not name.endswith(".npy"):
            raise ValueError("not an npy 1.0 member")
        hlen, = struct.unpack_from("<H", raw, 8)
        m = _NPY_HEADER.fullmatch(raw[10: 10 + hlen].decode("latin1").rstrip(" \n"))
        if m is None:
            raise ValueError("unusual npy header")
        shape = tuple(int(v) for v in m.group(2).replace(",", " ").split())
        dtype = np.dtype(m.group(1))
        a = np.frombuffer(raw, dtype, offset=10 + hlen)
        if a.size != math.prod(shape):
            raise ValueError("npy size")
        out[name[:-4]] = a.reshape(shape)
    return out


_REVERSED_BITS = bytes(int(f"{b:08b}"[::-1], 2) for b in range(256))
"""``bytes.translate`` table reversing the bit order of each byte."""


@dataclass
class MosaicMasks:
    """The loaded ``masks.npz`` of one mosaic."""

    path: Path
    factor: int
    cells: int
    rows: dict[tuple[int, int, int], int]
    """(z, x, y) -> row in ``may``/``sure`` for non-empty tiles, -1 for empty tile files."""
    may: np.ndarray
    sure: np.ndarray
    sure_row: list[int]
    nbytes_file: int
    _bits: dict[tuple[int, bool, int, int, int, int], int] = field(
        default_factory=dict, repr=False, compare=False)
    """Bitsets made by :meth:`bits`."""
    _words: tuple[np.ndarray, np.ndarray, np.ndarray] | None = field(
        default=None, repr=False, compare=False)
    _levels: tuple[np.ndarray, dict[int, tuple[int, int, int]]] | None = field(
        default=None, repr=False, compare=False)
    derived: dict[Hashable, Any] = field(default_factory=dict, repr=False, compare=False)
    """Data derived from these masks once and kept with them (:mod:`.kernel`'s rows)."""

    @classmethod
    def load(cls, path: Path) -> MosaicMasks:
        return cls.from_arrays(path, read_npz(path))

    @classmethod
    def from_arrays(cls, path: Path, f: Mapping[str, np.ndarray]) -> MosaicMasks:
        """The masks from the arrays of their file (:func:`read_npz`)."""
        rows: dict[tuple[int, int, int], int] = {}
        k = 0
        for t, ne in zip(f["tiles"].tolist(), f["nonempty"].tolist(), strict=True):
            rows[(t[0], t[1], t[2])] = k if ne else -1
            k += int(ne)
        factor = int(f["factor"])
        return cls(path, factor, int(f["tile_size"]) // factor, rows,
                   f["may"], f["sure"], f["sure_row"].tolist(), path.stat().st_size)

    def exists(self, z: int, x: int, y: int) -> bool:
        return (z, x, y) in self.rows

    def has_data(self, z: int, x: int, y: int) -> bool:
        return self.rows.get((z, x, y), -1) >= 0

    def tile(self, z: int, x: int, y: int) -> tuple[BoolArray, BoolArray] | None:
        """``(may, sure)`` masks of a tile, None when it has no data or no file."""
        i = self.rows.get((z, x, y), -1)
        if i < 0:
            return None
        n = self.cells
        may = np.unpackbits(self.may[i], count=n * n).reshape(n, n).view(bool)
        j = self.sure_row[i]
        if j < 0:
            return may, may
        sure = np.unpackbits(self.sure[j], count=n * n).reshape(n, n).view(bool)
        return may, sure

    def differs(self, i: int) -> bool:
        """Whether tile ``i``'s (its row in ``may``) sure mask differs from its may mask."""
        return self.sure_row[i] >= 0

    def unpacked(self, i: int) -> tuple[BoolArray, BoolArray]:
        """``(may, sure)`` of tile ``i`` (its row in ``may``), ``cells x cells`` each."""
        n = self.cells
        may = np.unpackbits(self.may[i], count=n * n).reshape(n, n).view(bool)
        j = self.sure_row[i]
        if j < 0:
            return may, may
        return may, np.unpackbits(self.sure[j], count=n * n).reshape(n, n).view(bool)

    def bits(self, i: int, sure: bool, step: int, row_phase: int, col_phase: int,
             width: int) -> int | None:
        """Tile ``i``'s may (or sure) mask sampled every ``step`` cells from cell
        ``(row_phase, col_phase)``, ``A = M[row_phase::step, col_phase::step]``, as a bitset
        of row stride ``width`` (:func:`~.cull.to_bits`: bit ``width a + b`` is ``A[a, b]``),
        made once and kept (about ``width x cells / step`` bits); None when a row of ``A``
        is wider than ``width``.  Thread-safe (two threads may make the same one)."""
        key = (i, sure and self.sure_row[i] >= 0, step, row_phase, col_phase, width)
        got = self._bits.get(key)
        if got is None:
            n = self.cells
            if step == 1 and width == n and n % 8 == 0:
                # the packed rows as they are, each byte's bits reversed (np.packbits puts
                # the first cell in the high bit): one C call
                row = self.sure[self.sure_row[i]] if key[1] else self.may[i]
                got = int.from_bytes(row.tobytes().translate(_REVERSED_BITS), "little")
            else:
                a = self.unpacked(i)[1 if key[1] else 0][row_phase::step, col_phase::step]
                got = -1 if a.shape[1] > width else to_bits(a, 0, 0, width)
            self._bits[key] = got
        return None if got < 0 else got

    def prepare_bits(self) -> None:
        """Make ahead the bitsets :meth:`bits` gives for map tiles as wide as a mask, at one
        map pixel per cell (step 1): every tile's, from the packed rows with each byte's bits
        reversed in one C call (a warm-up, :meth:`MaskStore.preload`)."""
        n = self.cells
        if n % 8:
            return
        nb = n * n // 8
        for arr, sure in ((self.may, False), (self.sure, True)):
            if arr.shape[0] == 0 or arr.shape[1] != nb:
                continue
            buf = memoryview(arr.tobytes().translate(_REVERSED_BITS))
            rows = ([(j, i) for i, j in enumerate(self.sure_row) if j >= 0] if sure
                    else [(i, i) for i in range(arr.shape[0])])
            for j, i in rows:
                self._bits.setdefault((i, sure, 1, 0, 0, n),
                                      int.from_bytes(buf[j * nb: (j + 1) * nb], "little"))

    def words(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(may, sure, sure_row)`` for :mod:`.kernel`: the masks as rows of ``uint64`` words,
        ``(k, cells, ceil(cells / 64))`` and ``(len(sure), cells, ...)``, bit ``b`` of word ``w``
        of row ``r`` being cell ``(r, 64 w + b)`` (the bits past ``cells`` 0), and
        :attr:`sure_row` as int32.  Made once (a warm-up, :meth:`MaskStore.preload`): for
        ``cells`` a multiple of 64 the packed rows with each byte's bits reversed, in one C
        call.  Thread-safe (two threads may make them; the first kept stays).

        Examples
        --------
        >>> a = np.zeros((16, 16), bool); a[0, 1] = a[2, 15] = True
        >>> m = MosaicMasks(Path("m"), 1, 16, {(0, 0, 0): 0}, np.packbits(a.ravel())[None],
        ...                 np.zeros((0, 32), np.uint8), [-1], 0)
        >>> may, sure, rows = m.words()
        >>> may.shape, sure.shape, int(may[0, 0, 0]), int(may[0, 2, 0]), rows.tolist()
        ((1, 16, 1), (0, 16, 1), 2, 32768, [-1])
        """
        got = self._words
        if got is None:
            n = self.cells
            got = (_row_words(self.may, n), _row_words(self.sure, n),
                   np.array(self.sure_row, dtype=np.int32).reshape(-1))
            for a in got:
                a.flags.writeable = False
            if self._words is None:
                self._words = got
            got = self._words
        return got

    def levels(self) -> tuple[np.ndarray, dict[int, tuple[int, int, int]]]:
        """The row in :attr:`may` of every tile, level by level, for :mod:`.kernel`: one
        int32 array holding each level ``z``'s ``(ny, nx)`` table (-1 for tiles without data
        or file, :attr:`rows`; ``nx``, ``ny`` one more than the largest column and row
        present) from ``offset``, and ``{z: (offset, nx, ny)}``.  Made once.

        Examples
        --------
        >>> m = MosaicMasks(Path("m"), 1, 16, {(0, 0, 0): 0, (1, 1, 0): -1, (1, 0, 1): 1},
        ...                 np.zeros((2, 32), np.uint8), np.zeros((0, 32), np.uint8), [-1, -1], 0)
        >>> a, at = m.levels()
        >>> at, a.tolist()
        ({0: (0, 1, 1), 1: (1, 2, 2)}, [0, -1, -1, 1, -1])
        """
        got = self._levels
        if got is None:
            size: dict[int, tuple[int, int]] = {}
            for z, x, y in self.rows:
                nx, ny = size.get(z, (0, 0))
                size[z] = (max(nx, x + 1), max(ny, y + 1))
            at: dict[int, tuple[int, int, int]] = {}
            n = 0
            for z in sorted(size):
                at[z] = (n, *size[z])
                n += size[z][0] * size[z][1]
            a = np.full(n, -1, dtype=np.int32)
            for (z, x, y), i in self.rows.items():
                off, nx, _ = at[z]
                a[off + y * nx + x] = i
            a.flags.writeable = False
            got = self._levels = (a, at)
        return got

    def packed(self, z: int, x: int, y: int) -> tuple[np.ndarray, np.ndarray | None] | None:
        """``(may, sure)`` of a tile as packed bits (``np.packbits`` of the ``cells x cells``
        mask; ``sure`` None when it equals ``may``), None when it has no data or no file."""
        i = self.rows.get((z, x, y), -1)
        if i < 0:
            return None
        j = self.sure_row[i]
        return self.may[i], (None if j < 0 else self.sure[j])


def _row_words(packed: np.ndarray, n: int) -> np.ndarray:
    """Packed ``n x n`` masks (``np.packbits`` rows of :func:`build_masks`) as ``(k, n,
    ceil(n / 64))`` uint64 row words, first cell in the low bit (:meth:`MosaicMasks.words`)."""
    k, nw = packed.shape[0], -(-n // 64)
    if n % 64 == 0 and packed.shape[1] == n * n // 8:
        raw = np.frombuffer(packed.tobytes().translate(_REVERSED_BITS), dtype="<u8")
    else:
        cells = np.zeros((k, n, 64 * nw), dtype=np.uint8)
        cells[..., :n] = np.unpackbits(packed, axis=1, count=n * n).reshape(k, n, n)
        raw = np.packbits(cells, axis=-1, bitorder="little").view("<u8")
    out: np.ndarray = np.ascontiguousarray(raw.astype(np.uint64, copy=False).reshape(k, n, nw))
    return out


class MaskStore:
    """Loads ``masks.npz`` files lazily (building missing or stale ones with ``factor``) and
    keeps the ``capacity`` most recently used mosaics in memory.

    Thread-safe: a mosaic's file is loaded (or built) once however many threads ask for it at
    the same time, and threads asking for other mosaics meanwhile are not held up.
    """

    def __init__(self, capacity: int = 512, factor: int = 1) -> None:
        self.capacity = capacity
        self.factor = factor
        self._lru: OrderedDict[Path, MosaicMasks] = OrderedDict()
        self._lock = threading.Lock()
        self._loading: dict[Path, threading.Event] = {}
        self.loads = 0
        self.builds = 0
        self.missing: set[Path] = set()
        self.epoch = 0
        """Counts the masks dropped (evicted or forgotten): while it stays, a mosaic's masks,
        once given, stay what :meth:`for_mosaic` gives (what :mod:`.kernel` may keep)."""

    def masks(self, pyramid_dir: Path) -> MosaicMasks:
        while True:
            with self._lock:
                m = self._lru.get(pyramid_dir)
                if m is not None:
                    self._lru.move_to_end(pyramid_dir)
                    return m
                busy = self._loading.get(pyramid_dir)
                if busy is None:
                    mine = self._loading[pyramid_dir] = threading.Event()
            if busy is None:
                break
            busy.wait()  # another thread loads it; then take it from the LRU (or load it)
        try:
            path = pyramid_dir / MASKS_NAME
            arrays = self._fresh(path, pyramid_dir)
            built = arrays is None
            if arrays is None:
                build_masks(pyramid_dir, self.factor)
                arrays = read_npz(path)
            m = MosaicMasks.from_arrays(path, arrays)
            with self._lock:
                self.builds += built
                self.loads += 1
                self._lru[pyramid_dir] = m
                while len(self._lru) > self.capacity:
                    self._lru.popitem(last=False)
                    self.epoch += 1
            return m
        finally:
            with self._lock:
                self._loading.pop(pyramid_dir, None)
            mine.set()

    def _fresh(self, path: Path, pyramid_dir: Path) -> dict[str, np.ndarray] | None:
        """The arrays of ``path`` (read once) if it is up to date with the pyramid, else None."""
        try:
            if path.stat().st_mtime_ns < (pyramid_dir / "pyramid.json").stat().st_mtime_ns:
                return None
            f = read_npz(path)
            ok = (int(f["format"]) == MASKS_FORMAT and int(f["factor"]) == self.factor
                  and str(f["pyramid"]) == _pyramid_text(pyramid_dir))
            return f if ok else None
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
            return None  # unreadable: rebuilt

    def preload(self, pyramid_dirs: Sequence[Path],
                prepare: Callable[[MosaicMasks], Any] = MosaicMasks.prepare_bits) -> int:
        """Load the masks files of ``pyramid_dirs`` (at most :attr:`capacity`) that exist and
        are not older than their pyramid, each followed by ``prepare(masks)``: by default
        the bitsets of the Python loop (:meth:`MosaicMasks.prepare_bits`), for the plan kernel
        its rows (:func:`~.kernel.prepare`); return how many were loaded.  A warm-up, e.g. in a
        background thread at server start (:meth:`~.plan.Overlay.preload`): plans asked for
        meanwhile load what they need themselves, each file once (:meth:`masks`); missing
        or stale files are left to them (building one decodes every tile of its pyramid)."""
        n = 0
        for d in pyramid_dirs[: self.capacity]:
            try:
                if self._known(d) or (d / MASKS_NAME).stat().st_mtime_ns \
                        < (d / "pyramid.json").stat().st_mtime_ns:
                    continue
                prepare(self.masks(d))
                n += 1
            except (OSError, RovermapError):  # gone or bad meanwhile: a plan will say so
                continue
        return n

    def forget(self, pyramid_dir: Path) -> None:
        with self._lock:
            if self._lru.pop(pyramid_dir, None) is not None:
                self.epoch += 1

    @property
    def full(self) -> bool:
        """Whether the next masks loaded will drop the least recently used."""
        return len(self._lru) >= self.capacity

    def loaded(self, mosaic: PlacedMosaic) -> MosaicMasks | None:
        """The mosaic's masks if they are in memory (nothing loaded, nothing marked used)."""
        return self._lru.get(mosaic.pyramid_dir) if mosaic.pyramid_dir is not None else None

    def touch(self, mosaics: Sequence[PlacedMosaic]) -> None:
        """Mark the masks of ``mosaics`` as just used (least recently used are dropped
        first): what :meth:`for_mosaic` does, for masks a caller kept (:mod:`.kernel`, which
        calls it once the store is :attr:`full`: before, the order decides nothing)."""
        with self._lock:
            lru = self._lru
            for m in mosaics:
                d = m.pyramid_dir
                if d is not None and d in lru:
                    lru.move_to_end(d)

    def _known(self, pyramid_dir: Path) -> bool:
        with self._lock:
            return pyramid_dir in self._lru

    def for_mosaic(self, mosaic: PlacedMosaic) -> MosaicMasks | None:
        """The mosaic's masks; None when it has no complete pyramid yet (counted in
        :attr:`missing`; a client would get 404s)."""
        d = mosaic.pyramid_dir
        if d is None:
            raise InputError(f"mosaic {mosaic.point} has no pyramid folder")
        with self._lock:
            m = self._lru.get(d)
            if m is not None:
                self._lru.move_to_end(d)
                return m
        if not (d / "pyramid.json").exists():
            with self._lock:
                self.missing.add(d)
            return None
        return self.masks(d)

    def tile(self, mosaic: PlacedMosaic, z: int, x: int, y: int
             ) -> tuple[BoolArray, BoolArray] | None:
        """The tile's ``(may, sure)`` masks; None when it has no data, no file, or its mosaic
        has no complete pyramid yet (:meth:`for_mosaic`)."""
        m = self.for_mosaic(mosaic)
        return None if m is None else m.tile(z, x, y)

    def has_data(self, mosaic: PlacedMosaic, z: int, x: int, y: int) -> bool:
        """Whether the tile exists and has a valid pixel (without unpacking its mask)."""
        d = mosaic.pyramid_dir
        if d is None or (not self._known(d) and not (d / "pyramid.json").exists()):
            return False
        return self.masks(d).has_data(z, x, y)


TileKey = tuple[int, int, int]


class OverlayCache:
    """Plans per map tile, valid for one signature; hit/miss counters; spatial invalidation.

    Examples
    --------
    >>> c = OverlayCache(MapGrid())
    >>> c.get((15, 1, 1), ("a",)) is None, c.misses
    (True, 1)
    >>> c.put((15, 1, 1), ("a",), [(7, 2, 0, 0)])
    >>> c.get((15, 1, 1), ("a",)), c.hits
    ([(7, 2, 0, 0)], 1)
    >>> c.get((15, 1, 1), ("b",)) is None   # the mosaics there changed: stale, recomputed
    True
    """

    def __init__(self, grid: MapGrid, capacity: int = 200_000) -> None:
        self.grid = grid
        self.capacity = capacity
        self._entries: OrderedDict[TileKey, tuple[Hashable, Any]] = OrderedDict()
        self._by_z: dict[int, set[TileKey]] = {}
        self.hits = 0
        self.misses = 0
        self.stale = 0
        self.invalidated = 0

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, key: object) -> bool:
        return key in self._entries

    @property
    def hit_rate(self) -> float:
        n = self.hits + self.misses
        return self.hits / n if n else 0.0

    def get(self, key: TileKey, signature: Hashable) -> Any | None:
        e = self._entries.get(key)
        if e is not None and e[0] == signature:
            self._entries.move_to_end(key)
            self.hits += 1
            return e[1]
        if e is not None:
            self.stale += 1
            self._drop(key)
        self.misses += 1
        return None

    def put(self, key: TileKey, signature: Hashable, plan: Any) -> None:
        self._entries[key] = (signature, plan)
        self._entries.move_to_end(key)
        self._by_z.setdefault(key[0], set()).add(key)
        while len(self._entries) > self.capacity:
            old, _ = self._entries.popitem(last=False)
            self._by_z[old[0]].discard(old)

    def _drop(self, key: TileKey) -> None:
        if self._entries.pop(key, None) is not None:
            self._by_z[key[0]].discard(key)

    def keys_meeting(self, b: Bounds) -> list[TileKey]:
        """The cached map tiles whose area meets box ``b``."""
        out: list[TileKey] = []
        for z, keys in self._by_z.items():
            x0, x1, y0, y1 = self.grid.tile_range(z, b)
            n = (x1 - x0 + 1) * (y1 - y0 + 1)
            if n <= 0:
                continue
            if n < len(keys):
                out.extend(k for k in ((z, x, y) for y in range(y0, y1 + 1)
                                       for x in range(x0, x1 + 1)) if k in keys)
            else:
                out.extend(k for k in keys
                           if intersects(self.grid.tile_bounds(*k), b))
        return out

    def invalidate_mosaic(self, point: int, old_bounds: Bounds | None,
                          new_bounds: Bounds | None) -> int:
        """Drop the plans of map tiles meeting mosaic ``point``'s old or new footprint (either
        may be None: a new or a removed mosaic); return how many were dropped."""
        keys: set[TileKey] = set()
        for b in (old_bounds, new_bounds):
            if b is not None:
                keys.update(self.keys_meeting(b))
        for k in keys:
            self._drop(k)
        self.invalidated += len(keys)
        return len(keys)

    def clear(self) -> None:
        self._entries.clear()
        self._by_z.clear()
