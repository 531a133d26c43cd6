"""Coverage culling: which mosaic tiles add visible data to one map tile (paper, section III.C).

The paper's pipeline (its Fig. 6): binarize each candidate tile (valid data vs none), subtract
the coverage already drawn, erode the difference to drop small scattered specks, and draw the
tile only when something is left.

**Order.**  We feed candidates *top-most first* (reverse draw order) and accumulate the coverage
``C`` of the tiles we decided to draw.  Drawing back-to-front with "over" shows, at each pixel,
the top-most tile that has data there.  Going top-down, when tile ``T`` comes up every tile above
it has been decided, and ``C`` is exactly what the drawn tiles above ``T`` cover; pixels of ``T``
inside ``C`` are hidden by a drawn tile above (whatever is drawn below cannot change them), so
``T`` is needed only for ``N = M_T \\ C``.  A decision never has to be revisited, because tiles
fed later lie *below* ``T`` and cannot hide it.  (Bottom-up, one could not know whether a tile
will be hidden by tiles still to come.)  Only drawn tiles enter ``C``: a skipped tile covers
nothing, so a lower tile may still show through its specks.

**Tolerance.**  ``T`` is skipped when the erosion of ``N`` by a ``k x k`` square is empty, i.e.
``N`` holds no ``k x k`` block of pixels.  The culled picture then differs from the full one
only on such ``N`` of skipped tiles (there the full picture shows ``T``, the culled one shows a
lower tile or nothing); with ``k = 1`` (no erosion) the two pictures are identical.

**Masks.**  Masks may be coarser than the tiles (``masks.npz``, :mod:`.cache`).  The culler then
takes two masks per tile: ``may`` (a cell is set if *any* pixel under it has data, an upper
bound of the tile's data) to decide, and ``sure`` (set if *all* pixels have data, a lower bound)
to accumulate ``C``.  Both err towards drawing more, so the tolerance above still holds.

Everything is in *map-tile pixel space*: a mosaic tile's footprint sits in the map tile at a
fractional offset and scale (:class:`Placement`) and is sampled with nearest neighbour at the
map pixels' centres, as :func:`composite` draws it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from .index import Bounds

BoolArray = npt.NDArray[np.bool_]
Cells = npt.NDArray[np.intp] | slice
"""The cells one axis of a window samples: consecutive ones as a slice."""


def binarize(rgba: np.ndarray) -> BoolArray:
    """Valid-data mask of a tile: ``alpha > 0`` (band 4 of RGBA, band 2 of LA); tiles without
    alpha (RGB, grey) are valid everywhere.

    Examples
    --------
    >>> t = np.zeros((2, 2, 4), np.uint8); t[0, 1, 3] = 255
    >>> binarize(t).tolist()
    [[False, True], [False, False]]
    >>> binarize(np.zeros((1, 2, 3), np.uint8)).tolist()
    [[True, True]]
    """
    a = np.asarray(rgba)
    if a.ndim == 3 and a.shape[2] in (2, 4):
        return a[..., -1] > 0
    return np.ones(a.shape[:2], dtype=bool)


def has_block(new: BoolArray, k: int, edges: tuple[bool, bool, bool, bool] = (True,) * 4
              ) -> bool:
    """Whether ``new`` contains a full ``k x k`` block of set pixels, pixels just beyond the
    array edges flagged in ``edges`` (top, bottom, left, right) counting as set: the same as
    ``scipy.ndimage.binary_erosion(new, np.ones((k, k)), border_value=1).any()`` when all four
    edges are flagged (``k // 2`` pixels before and ``k - 1 - k // 2`` after each axis may lie
    beyond it), computed with ``2 (k - 1)`` shifted ANDs.

    Examples
    --------
    >>> a = np.zeros((5, 5), bool); a[1:4, 1:4] = True
    >>> b = a[1:4, 1:3]                        # 3 x 2, at the edges
    >>> has_block(a, 3), has_block(a, 4), has_block(b, 3), has_block(b, 3, (1, 1, 0, 0))
    (True, False, True, False)
    """
    if k <= 1:
        return bool(new.any())
    before, after = k // 2, k - 1 - k // 2
    top, bottom, left, right = edges
    h, w = new.shape
    pt, pb = (before if top else 0), (after if bottom else 0)
    pl, pr = (before if left else 0), (after if right else 0)
    hh, ww = h + pt + pb, w + pl + pr
    if hh < k or ww < k:
        return False
    if (pt or pb or pl or pr) and h >= k and w >= k and _block_inside(new, k):
        return True  # a block inside is one with the borders too: skip the padding
    if pt or pb or pl or pr:  # the flagged borders, set (np.pad costs ten times more)
        a = np.ones((hh, ww), dtype=bool)
        a[pt: pt + h, pl: pl + w] = new
    else:
        a = new
    return _block_inside(a, k)


def _block_inside(a: BoolArray, k: int) -> bool:
    """Whether ``a`` holds a ``k x k`` block of set pixels (nothing beyond its edges)."""
    h, w = a.shape
    r = a[:, : w - k + 1] & a[:, 1: w - k + 2]
    for i in range(2, k):
        r &= a[:, i: w - k + 1 + i]
    c = r[: h - k + 1] & r[1: h - k + 2]
    for i in range(2, k):
        c &= r[i: h - k + 1 + i]
    return bool(c.any())


def adds_coverage(mask: BoolArray, covered: BoolArray, erosion: int = 3) -> bool:
    """Whether a tile with data ``mask`` adds more than specks to the drawn coverage ``covered``.

    True iff ``E_k(M and not C)`` is non-empty, where ``E_k`` is binary erosion by a ``k x k``
    square (``k = erosion``; ``k <= 1``: no erosion), i.e. iff the new pixels contain a full
    ``k x k`` block (:func:`has_block`).  Pixels beyond the array edge count as new (the area
    may continue into the neighbouring map tile, so it is not a speck).

    Examples
    --------
    >>> m = np.zeros((8, 8), bool); m[2:6, 2:6] = True
    >>> c = np.zeros((8, 8), bool)
    >>> adds_coverage(m, c)                    # a 4 x 4 block is new
    True
    >>> c[2:6, 2:5] = True                     # only a 1-pixel column stays new
    >>> adds_coverage(m, c), adds_coverage(m, c, erosion=1)
    (False, True)
    """
    new = np.asarray(mask, dtype=bool) & ~np.asarray(covered, dtype=bool)
    return has_block(new, erosion)


@dataclass(frozen=True)
class Placement:
    """Where a mosaic tile lies in a map tile, in map pixels: top-left corner at fractional
    ``(col, row)``, side ``size`` (the tile is square).

    Examples
    --------
    >>> placement_for((1.0, 0.0, 3.0, 2.0), (0.0, 0.0, 4.0, 4.0), 0.5)
    Placement(col=2.0, row=4.0, size=4.0)
    """

    col: float
    row: float
    size: float


def placement_for(tile_bounds: Bounds, map_bounds: Bounds, map_resolution: float) -> Placement:
    """The :class:`Placement` of a footprint in a map tile: ``col = (tx0 - bx0) / m``,
    ``row = (by1 - ty1) / m``, ``size = (tx1 - tx0) / m`` for map resolution ``m``."""
    return Placement((tile_bounds[0] - map_bounds[0]) / map_resolution,
                     (map_bounds[3] - tile_bounds[3]) / map_resolution,
                     (tile_bounds[2] - tile_bounds[0]) / map_resolution)


def sample_indices(n: int, offset: float, size: float, length: int) -> tuple[int, np.ndarray]:
    """Nearest-neighbour sampling along one axis: map pixel ``j`` (centre ``j + 0.5``) reads
    cell ``floor((j + 0.5 - offset) * n / size)`` of an ``n``-cell array spanning ``size`` map
    pixels from ``offset``.  Returns the first map pixel inside and the cell indices of the
    consecutive map pixels inside ``[0, length)``.

    Examples
    --------
    >>> sample_indices(4, 1.0, 8.0, 6)
    (1, array([0, 0, 1, 1, 2]))
    """
    j0 = max(0, math.ceil(offset - 0.5 - 1e-9))
    j1 = min(length, math.ceil(offset + size - 0.5 - 1e-9))
    if j1 <= j0:
        return j0, np.zeros(0, dtype=np.intp)
    # (j + 0.5 - offset) * (n / size), floored, in place: this runs for every candidate
    # tile of every plan, where numpy's per-call overhead is most of the cost
    j = np.arange(j0, j1, dtype=np.float64)
    j += 0.5
    j -= offset
    j *= n / size
    np.floor(j, out=j)
    u = j.astype(np.intp)
    np.minimum(u, n - 1, out=u)
    np.maximum(u, 0, out=u)
    return j0, u


def unit_cells(n: int, offset: float, size: float, length: int
               ) -> tuple[int, int, slice] | None:
    """:func:`sample_indices` without numpy when a map pixel spans 1 or 2 tile cells (up to
    float error): ``(j0, j1, cells)``, map pixels ``[j0, j1)`` reading the cells of the slice
    ``cells`` (step 1 or 2), or None when that cannot be told exactly this way (then use
    :func:`sample_indices`).

    Pixel ``j`` reads cell ``floor(fl(fl((j + 1/2) - o) * s))``, ``s = n / size`` and ``fl``
    the float rounding.  Write ``o = q + f``, ``q = floor(o)``, ``d = 1/2 - f`` in
    ``(-1/2, 1/2]``: the exact value is ``s (j - q + d)``.  Let ``S`` be the integer nearest
    ``s`` (1 or 2) and ``X`` a bound of ``|j - q + d|`` over the pixels; the float result
    differs from ``S (j - q) + S d`` by at most ``E = X |s - S| + 2 S X 2**-52`` (the deviation
    of ``s``, two roundings).  When ``S d`` is farther than ``E + 1e-12`` from every integer,
    the cell is exactly ``S (j - q) + floor(S d)``: an arithmetic sequence of step ``S``.
    (With ``s == 1`` exactly and ``d >= 0`` no rounding crosses an integer either: the value
    lies in ``[j - q, j - q + 1/2]`` and integers are floats.)  None also when the cells would
    need clipping to ``[0, n)``.

    Examples
    --------
    >>> unit_cells(4, 1.0, 4.0, 6), sample_indices(4, 1.0, 4.0, 6)
    ((1, 5, slice(0, 4, 1)), (1, array([0, 1, 2, 3])))
    >>> unit_cells(4, 1.7, 4.0, 6), sample_indices(4, 1.7, 4.0, 6)
    ((2, 6, slice(0, 4, 1)), (2, array([0, 1, 2, 3])))
    >>> unit_cells(8, 0.2, 4.0, 6), sample_indices(8, 0.2, 4.0, 6)
    ((0, 4, slice(0, 7, 2)), (0, array([0, 2, 4, 6])))
    >>> unit_cells(4, 1.0, 8.0, 6) is None          # a cell spans 2 pixels: not a slice
    True
    """
    sc = n / size
    big = 2 if sc > 1.5 else 1
    if abs(sc - big) > 1e-9 or not -1e6 < offset < 1e6:
        return None
    q = math.floor(offset)
    d = 0.5 - (offset - q)
    j0 = max(0, math.ceil(offset - 0.5 - 1e-9))
    j1 = min(length, math.ceil(offset + size - 0.5 - 1e-9))
    if j1 <= j0:
        return j0, j0, slice(0, 0)
    if sc == 1.0 and d >= 0:
        c = -q
    else:
        x = max(abs(j0 - q + d), abs(j1 - 1 - q + d)) + 1.0
        err = x * abs(sc - big) + 2 * big * x * 2.0**-52 + 1e-12
        v = big * d
        fv = math.floor(v)
        if v - fv <= err or fv + 1 - v <= err:
            return None
        c = -big * q + fv
    first, last = big * j0 + c, big * (j1 - 1) + c
    if first < 0 or last > n - 1:
        return None
    return j0, j1, slice(first, last + 1, big)


@dataclass(frozen=True)
class Window:
    """The map pixels a placed tile covers, and the tile cells each of them samples."""

    r0: int
    c0: int
    rows: np.ndarray = field(repr=False)
    cols: np.ndarray = field(repr=False)
    unit: bool = False
    """One map pixel per tile cell: ``rows`` and ``cols`` are consecutive."""

    @property
    def empty(self) -> bool:
        return self.rows.size == 0 or self.cols.size == 0

    @property
    def slices(self) -> tuple[slice, slice]:
        return (slice(self.r0, self.r0 + self.rows.size), slice(self.c0, self.c0 + self.cols.size))

    def sample(self, a: np.ndarray) -> np.ndarray:
        """The cells of ``a`` (the tile's array) under the window's pixels: a view when they
        are one to one (map and tile at the same resolution), else a nearest-neighbour copy."""
        r, c = self.rows, self.cols
        if self.unit:
            return a[r[0]:r[-1] + 1, c[0]:c[-1] + 1]
        # Two 1-D takes are several times faster than one 2-D fancy index.
        return np.take(np.take(a, r, axis=0), c, axis=1)


def window(placement: Placement, n: int, shape: tuple[int, int]) -> Window:
    """The :class:`Window` of an ``n x n`` array placed at ``placement`` in a map tile of
    ``shape`` pixels.

    Examples
    --------
    >>> w = window(Placement(-2.0, 3.0, 4.0), 2, (8, 8))
    >>> w.slices, w.rows.tolist(), w.cols.tolist()
    ((slice(3, 7, None), slice(0, 2, None)), [0, 0, 1, 1], [1, 1])
    """
    r0, rows = sample_indices(n, placement.row, placement.size, shape[0])
    c0, cols = sample_indices(n, placement.col, placement.size, shape[1])
    # consecutive cells: first the cheap necessary condition (a non-decreasing sequence)
    unit = (rows.size > 0 and cols.size > 0
            and int(rows[-1]) - int(rows[0]) == rows.size - 1
            and int(cols[-1]) - int(cols[0]) == cols.size - 1
            and bool((np.diff(rows) == 1).all()) and bool((np.diff(cols) == 1).all()))
    return Window(r0, c0, rows, cols, unit)


class GridBits:
    """Constant bitsets of an ``h x w`` map tile, for :class:`CoverageCuller`.

    A *bitset* is a Python int whose bit ``w r + c`` stands for map pixel ``(r, c)`` (row
    major, bit 0 the top-left pixel).  A bitwise AND, OR or shift of two such ints is one C
    loop over ``w h / 8`` bytes (8 KB for 256 x 256, about a microsecond), where the same on
    numpy arrays costs several microseconds of call overhead each, releases the interpreter
    lock (which other server threads then hold for up to a switch interval) and allocates.

    ``cols_below[c]``: the pixels of the columns ``< c`` (all rows); ``rows_below[r]``: those of
    the rows ``< r``; a rectangle is ``(cols_below[c1] ^ cols_below[c0]) & (rows_below[r1] ^
    rows_below[r0])`` (:meth:`rect`).

    Examples
    --------
    >>> g = grid_bits(2, 3)
    >>> bin(g.full), bin(g.rect(0, 1, 1, 3)), bin(g.cols_below[1])
    ('0b111111', '0b110', '0b1001')
    """

    __slots__ = ("cols_below", "full", "h", "rows_below", "w")

    def __init__(self, h: int, w: int) -> None:
        self.h, self.w = h, w
        self.full = (1 << (w * h)) - 1
        rep = self.full // ((1 << w) - 1)  # bit w r of every row r
        self.cols_below = tuple(((1 << c) - 1) * rep for c in range(w + 1))
        self.rows_below = tuple((1 << (w * r)) - 1 for r in range(h + 1))

    def rect(self, r0: int, r1: int, c0: int, c1: int) -> int:
        """The pixels of rows ``[r0, r1)`` and columns ``[c0, c1)`` (inside the map tile)."""
        return ((self.cols_below[c1] ^ self.cols_below[c0])
                & (self.rows_below[r1] ^ self.rows_below[r0]))


@functools.lru_cache(maxsize=8)
def grid_bits(h: int, w: int) -> GridBits:
    """The :class:`GridBits` of an ``h x w`` map tile (made once: 2 MB for 256 x 256)."""
    return GridBits(h, w)


def to_bits(a: BoolArray, r0: int, c0: int, w: int) -> int:
    """The bitset (:class:`GridBits`) of the boolean array ``a`` placed with its first cell at
    pixel ``(r0, c0)`` of a map tile ``w`` pixels wide: bit ``w (r0 + i) + c0 + j`` is
    ``a[i, j]`` (``c0 + a.shape[1] <= w``).

    Examples
    --------
    >>> bin(to_bits(np.array([[True, False], [True, True]]), 1, 1, 3))
    '0b110010000'
    """
    hh, ww = a.shape
    if c0 == 0 and ww == w:
        buf = a
    else:
        buf = np.zeros((hh, w), dtype=bool)
        buf[:, c0: c0 + ww] = a
    return int.from_bytes(np.packbits(buf, bitorder="little").tobytes(), "little") << (w * r0)


def from_bits(bits: int, h: int, w: int) -> BoolArray:
    """The ``h x w`` boolean array of a bitset (:func:`to_bits` inverted).

    Examples
    --------
    >>> from_bits(0b110010000, 3, 3).astype(int).tolist()
    [[0, 0, 0], [0, 1, 0], [0, 1, 1]]
    """
    raw = np.frombuffer(bits.to_bytes((w * h + 7) // 8, "little"), dtype=np.uint8)
    out: BoolArray = np.unpackbits(raw, count=w * h, bitorder="little").view(bool).reshape(h, w)
    return out


def has_block_bits(new: int, k: int, g: GridBits) -> bool:
    """:func:`has_block` of a whole map tile given as a bitset (:class:`GridBits`), pixels
    beyond all four edges counting as set: whether ``E_k(N)`` is non-empty, ``E_k`` the
    erosion by a ``k x k`` square with ``b = k // 2`` pixels before and ``a = k - 1 - b`` after
    each axis (``scipy.ndimage.binary_erosion(N, ones((k, k)), border_value=1)``).

    The erosion is separable: ``E_k(N) = V(H(N))`` with ``H(N)(r, c) = AND_{d=-b..a}
    N(r, c + d)`` and ``V`` the same along the columns.  ``N(r, c + d)`` for all ``(r, c)`` is
    ``N`` shifted right by ``d`` bits (``d > 0``; left for ``d < 0``), except where ``c + d``
    falls beyond the tile's edge: there the shift brings in a pixel of the next (previous) row,
    and the OR with the columns ``c >= w - d`` (``c < -d``) sets it, as the border is set.
    Vertically the shift is by ``w d`` bits and the edge rows are set likewise.  Bits the left
    shifts carry beyond the tile are cleared by the AND with ``N``.

    Examples
    --------
    >>> g = grid_bits(5, 5)
    >>> a = np.zeros((5, 5), bool); a[1:4, 1:4] = True
    >>> has_block_bits(to_bits(a, 0, 0, 5), 3, g), has_block_bits(to_bits(a, 0, 0, 5), 4, g)
    (True, False)
    >>> has_block_bits(to_bits(a[1:4, 1:3], 0, 0, 5), 3, g)   # 3 x 2 at the left edge
    True
    """
    if k <= 1:
        return new != 0
    w, h, full = g.w, g.h, g.full
    before, after = k // 2, k - 1 - k // 2
    cols, rows = g.cols_below, g.rows_below
    r = new
    for d in range(1, after + 1):
        r &= (new >> d) | (full ^ cols[max(0, w - d)])
    for d in range(1, before + 1):
        r &= (new << d) | cols[min(d, w)]
    if not r:
        return False
    v = r
    for d in range(1, after + 1):
        v &= (r >> (w * d)) | (full ^ rows[max(0, h - d)])
    for d in range(1, before + 1):
        v &= (r << (w * d)) | rows[min(d, h)]
    return v != 0


class CoverageCuller:
    """Decides, for one map tile, which candidate mosaic tiles to draw.

    Feed candidates top-most first (module docstring); :meth:`feed` answers whether to draw the
    tile, :attr:`is_done` turns true once the map tile is fully covered, after which no further
    candidate can add anything and need not even be fetched (after rio-tiler's
    ``MosaicMethodBase``).  :meth:`hidden` tells, from a placement alone, that a tile cannot
    add anything (its window is already covered), so that its mask need not even be loaded.

    The decisions are exactly those of the reference ``adds_coverage(window.sample(M), C)``
    on the tile's :func:`window` (tests/overlay/test_exact.py checks it).  The work is done
    on bitsets of the whole map tile (:class:`GridBits`): the pixels not covered yet ``F``,
    a tile's sampled mask ``X`` (restricted to its window), its new pixels ``N = X & F``, the
    erosion test :func:`has_block_bits`, and ``F ^= F & S`` for a drawn tile's sure mask
    ``S``: a few big-integer operations per candidate instead of some fifteen numpy calls.
    :meth:`feed_masks_at` takes a mosaic's masks (:class:`~.cache.MosaicMasks`), whose bitsets
    per tile and sampling it keeps, so a tile at one map pixel per cell (or per two) is placed
    with one shift; sampling indices are computed once per placement axis.

    Examples
    --------
    >>> cull = CoverageCuller((4, 4), erosion=1)
    >>> full = np.ones((2, 2), bool)
    >>> cull.feed(full, Placement(0.0, 0.0, 4.0)), cull.is_done
    (True, True)
    >>> cull.feed(full, Placement(0.0, 0.0, 4.0))
    False
    """

    def __init__(self, shape: tuple[int, int] = (256, 256), erosion: int = 3) -> None:
        self.shape = shape
        self.erosion = int(erosion)
        self._g = grid_bits(shape[0], shape[1])
        self._free = self._g.full
        """The pixels not covered yet, as a bitset."""
        self._axes: dict[tuple[int, float, float, int], tuple[int, int, Cells]] = {}
        self._spans: dict[tuple[float, float, int], tuple[int, int, int]] = {}

    @property
    def covered(self) -> BoolArray:
        """The coverage ``C`` drawn so far, as an array of the map tile's shape."""
        return ~from_bits(self._free, *self.shape)

    @property
    def is_done(self) -> bool:
        return self._free == 0

    def span(self, offset: float, size: float, axis: int) -> tuple[int, int, int]:
        """The map pixels ``[j0, j1)`` along ``axis`` (0: rows) whose centres a tile at
        ``offset`` and of side ``size`` covers, and the bitset of those rows (columns), 0
        when there are none.  Kept per ``(offset, size, axis)`` for this map tile."""
        key = (offset, size, axis)
        got = self._spans.get(key)
        if got is not None:
            return got
        length = self.shape[axis]
        j0 = max(0, math.ceil(offset - 0.5 - 1e-9))
        j1 = min(length, math.ceil(offset + size - 0.5 - 1e-9))
        below = self._g.rows_below if axis == 0 else self._g.cols_below
        out = self._spans[key] = (j0, j1, below[j1] ^ below[j0] if j0 < j1 else 0)
        return out

    def hidden(self, placement: Placement) -> bool:
        """Whether a tile at ``placement`` certainly adds nothing: the map tile is
        done, the tile lies outside it, or every map pixel of its window is covered already
        (then ``M \\ C`` is empty whatever its mask ``M``)."""
        return not self.uncovered(self.span(placement.row, placement.size, 0)[2]
                                  & self.span(placement.col, placement.size, 1)[2])

    def uncovered(self, rect: int) -> bool:
        """Whether any pixel of the bitset ``rect`` is not covered yet: :meth:`hidden` is
        ``not uncovered(span(row, size, 0)[2] & span(col, size, 1)[2])``."""
        return bool(self._free & rect)

    def feed(self, tile_mask: BoolArray, placement: Placement,
             sure: BoolArray | None = None) -> bool:
        """Whether to draw a tile whose data mask is ``tile_mask`` (an upper bound when masks
        are coarse) placed at ``placement``; ``sure`` (default ``tile_mask``) is the part it
        certainly covers, added to the coverage when the tile is drawn."""
        if not self._free:
            return False
        n = tile_mask.shape[0]
        r0, r1, rows = self._sampler(n, placement.row, placement.size, self.shape[0])
        c0, c1, cols = self._sampler(n, placement.col, placement.size, self.shape[1])
        if r1 <= r0 or c1 <= c0:
            return False
        w = self.shape[1]

        def bits(a: BoolArray) -> int:
            a = a[rows] if isinstance(rows, slice) else np.take(a, rows, axis=0)
            a = a[:, cols] if isinstance(cols, slice) else np.take(a, cols, axis=1)
            return to_bits(a, r0, c0, w)

        s = None if sure is None or sure is tile_mask else sure
        return self._decide(bits(tile_mask), None if s is None else (lambda: bits(s)))

    def feed_masks_at(self, masks: MaskBits, i: int, row: float, col: float, size: float,
                      rect: int | None = None) -> bool:
        """:meth:`feed` for tile ``i`` of a mosaic's masks (:class:`~.cache.MosaicMasks`) at
        ``Placement(col, row, size)`` (``rect``: the bitset of its window, ``span(row, size,
        0)[2] & span(col, size, 1)[2]``, when known): when its window reads the cells of a
        slice (step 1 or 2) on both axes, the mask's bitset for that sampling
        (:meth:`~.cache.MosaicMasks.bits`, made once) shifted into place; otherwise the
        unpacked masks through :meth:`feed`."""
        if not self._free:
            return False
        n = masks.cells
        r0, r1, rows = self._sampler(n, row, size, self.shape[0])
        c0, c1, cols = self._sampler(n, col, size, self.shape[1])
        if r1 <= r0 or c1 <= c0:
            return False
        if isinstance(rows, slice) and isinstance(cols, slice) \
                and (rows.step or 1) == (cols.step or 1):
            s = rows.step or 1
            w = self.shape[1]
            pr, pc = int(rows.start) % s, int(cols.start) % s
            a = masks.bits(i, False, s, pr, pc, w)
            if a is not None:
                # cell rows.start of the mask is row rows.start // s of the sampled bitset
                t = w * (r0 - int(rows.start) // s) + c0 - int(cols.start) // s
                win = (self.span(row, size, 0)[2] & self.span(col, size, 1)[2]
                       if rect is None else rect)

                def place(b: int) -> int:
                    return (b << t if t >= 0 else b >> -t) & win

                sure = (None if not masks.differs(i) else
                        (lambda: place(masks.bits(i, True, s, pr, pc, w) or 0)))
                return self._decide(place(a), sure)
        may, sure_mask = masks.unpacked(i)
        return self.feed(may, Placement(col, row, size), sure_mask)

    def _decide(self, x: int, sure: Callable[[], int] | None) -> bool:
        """The decision on a tile whose sampled mask, placed in the map tile and restricted to
        its window, is the bitset ``x`` (``sure``: its sure mask likewise, made when needed;
        None: as ``x``)."""
        free = self._free
        new = x & free
        if not new:
            return False
        # Only the window can hold new pixels; beyond it lie unset map pixels, except past
        # the map tile's own edges, which count as set (see adds_coverage).
        if self.erosion > 1 and not has_block_bits(new, self.erosion, self._g):
            return False
        add = new if sure is None else sure()
        self._free = free ^ (free & add)
        return True

    def _sampler(self, n: int, offset: float, size: float, length: int
                 ) -> tuple[int, int, Cells]:
        """Map pixels ``[j0, j1)`` of one axis inside the map tile and the cells they sample
        (:func:`sample_indices`): a slice when those are consecutive, else the index array;
        kept per placement axis for this map tile."""
        key = (n, offset, size, length)
        got = self._axes.get(key)
        if got is not None:
            return got
        got = unit_cells(n, offset, size, length)
        if got is not None:
            self._axes[key] = got
            return got
        j0, u = sample_indices(n, offset, size, length)
        j1 = j0 + u.size
        cells: Cells = u
        if u.size and int(u[-1]) - int(u[0]) == u.size - 1 and bool((np.diff(u) == 1).all()):
            cells = slice(int(u[0]), int(u[-1]) + 1)
        out = self._axes[key] = (j0, j1, cells)
        return out


class MaskBits(Protocol):
    """What :meth:`CoverageCuller.feed_masks_at` needs of a mosaic's masks
    (:class:`~.cache.MosaicMasks`)."""

    @property
    def cells(self) -> int: ...

    def bits(self, i: int, sure: bool, step: int, row_phase: int, col_phase: int,
             width: int) -> int | None: ...

    def differs(self, i: int) -> bool: ...

    def unpacked(self, i: int) -> tuple[BoolArray, BoolArray]: ...


def composite(view: np.ndarray, tile: np.ndarray, placement: Placement) -> None:
    """Draw an RGBA ``tile`` over ``view`` (both uint8, straight alpha, as a canvas holds them)
    in place, nearest-neighbour at pixel centres, with the "over" operator:
    ``a = a_s + a_d (1 - a_s)``, ``c = (c_s a_s + c_d a_d (1 - a_s)) / a`` (alphas in [0, 1]).
    Tiles whose alpha is only 0 or 255 (the usual mosaic tile) are a masked copy.

    Examples
    --------
    >>> v = np.zeros((2, 2, 4), np.uint8)
    >>> t = np.zeros((1, 1, 4), np.uint8); t[0, 0] = (255, 0, 0, 255)
    >>> composite(v, t, Placement(1.0, 0.0, 1.0)); v[0].tolist()
    [[0, 0, 0, 0], [255, 0, 0, 255]]
    """
    w = window(placement, tile.shape[0], view.shape[:2])
    if w.empty:
        return
    src = w.sample(tile)
    dst = view[w.slices]
    if src.ndim == 2 or src.shape[2] == 3:  # opaque (JPEG, grey)
        dst[..., :3] = src[..., None] if src.ndim == 2 else src
        dst[..., 3] = 255
        return
    a8 = src[..., 3]
    if not ((a8 - np.uint8(1)) < 254).any():      # alpha only 0 or 255: copy opaque pixels
        if src.strides[2] == 1 and dst.strides[2] == 1:   # as one uint32 per pixel
            s32, d32 = src.view(np.uint32)[..., 0], dst.view(np.uint32)[..., 0]
            np.copyto(d32, s32, where=a8 == 255)
        else:
            np.copyto(dst, src, where=(a8 == 255)[..., None])
        return
    a_s = a8[..., None].astype(np.float32) / 255.0
    a_d = dst[..., 3:4].astype(np.float32) / 255.0
    a = a_s + a_d * (1 - a_s)
    c = src[..., :3] * a_s + dst[..., :3] * (a_d * (1 - a_s))
    with np.errstate(invalid="ignore", divide="ignore"):
        rgb = np.where(a > 0, c / np.where(a > 0, a, 1), 0)
    dst[..., :3] = np.clip(np.round(rgb), 0, 255).astype(np.uint8)
    dst[..., 3:4] = np.clip(np.round(a * 255), 0, 255).astype(np.uint8)
