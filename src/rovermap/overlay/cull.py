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

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .index import Bounds

BoolArray = npt.NDArray[np.bool_]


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
    a = np.pad(new, ((before if top else 0, after if bottom else 0),
                     (before if left else 0, after if right else 0)), constant_values=True)
    h, w = a.shape
    if h < k or w < k:
        return False
    r = a[:, : w - k + 1].copy()
    for i in range(1, k):
        r &= a[:, i: w - k + 1 + i]
    c = r[: h - k + 1].copy()
    for i in range(1, k):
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
    j = np.arange(j0, j1, dtype=np.float64)
    u = np.floor((j + 0.5 - offset) * (n / size)).astype(np.intp)
    np.clip(u, 0, n - 1, out=u)
    return j0, u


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
    unit = (rows.size > 0 and cols.size > 0
            and bool(np.all(np.diff(rows) == 1)) and bool(np.all(np.diff(cols) == 1)))
    return Window(r0, c0, rows, cols, unit)


class CoverageCuller:
    """Decides, for one map tile, which candidate mosaic tiles to draw.

    Feed candidates top-most first (module docstring); :meth:`feed` answers whether to draw the
    tile, :attr:`is_done` turns true once the map tile is fully covered, after which no further
    candidate can add anything and need not even be fetched (after rio-tiler's
    ``MosaicMethodBase``).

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
        self.covered: BoolArray = np.zeros(shape, dtype=bool)
        self._n_covered = 0
        self._size = shape[0] * shape[1]

    @property
    def is_done(self) -> bool:
        return self._n_covered >= self._size

    def feed(self, tile_mask: BoolArray, placement: Placement,
             sure: BoolArray | None = None) -> bool:
        """Whether to draw a tile whose data mask is ``tile_mask`` (an upper bound when masks
        are coarse) placed at ``placement``; ``sure`` (default ``tile_mask``) is the part it
        certainly covers, added to the coverage when the tile is drawn."""
        if self.is_done:
            return False
        w = window(placement, tile_mask.shape[0], self.shape)
        if w.empty:
            return False
        sl = w.slices
        cov = self.covered[sl]
        new = w.sample(tile_mask) & ~cov
        if not new.any():
            return False
        if self.erosion > 1:
            # Only the window can hold new pixels; beyond it lie unset map pixels, except past
            # the map tile's own edges, which count as set (see adds_coverage).
            edges = (sl[0].start == 0, sl[0].stop == self.shape[0],
                     sl[1].start == 0, sl[1].stop == self.shape[1])
            if not has_block(new, self.erosion, edges):
                return False
        add = w.sample(tile_mask if sure is None else sure) & ~cov
        self._n_covered += int(np.count_nonzero(add))
        cov |= add
        return True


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
