"""Navcam height maps and overhead images from a stereo XYZ point cloud (paper section III.A).

The paper's recipe, parameterised:

1. A ``size_m`` x ``size_m`` square (30 m) centred on the rover origin is cut into square cells
   of ``cell_m`` (2 cm), giving an ``n x n`` grid with ``n = size_m / cell_m`` (1500).
2. Each cell takes the **highest** point that falls in it.
3. A ``median x median`` (7 x 7) median filter over the *valid* neighbours of each valid cell
   removes outlier spikes; cells that had no point stay holes (NaN).

Conventions (GDAL's, and rovermap's everywhere):

* Points are ``(x east, y north, z up)`` in metres relative to the rover.
* The array is ``(row, col)``, row 0 at the north edge, col 0 at the west edge; the grid's
  north-west corner is at ``(-size_m/2, +size_m/2)``.
* A cell contains its north-west corner: with ``h = size_m / 2``::

      col = floor((x + h) / cell_m)        row = floor((h - y) / cell_m)

  computed in float64.  A point is kept exactly when ``0 <= col < n`` and ``0 <= row < n``,
  i.e. ``x`` in ``[-h, h)`` and ``y`` in ``(-h, h]`` (up to the rounding of that formula, which
  is the definition).  A point exactly on a cell's west or north edge belongs to that cell.
* Points with a non-finite coordinate (NaN, inf) are ignored.
* Heights are chosen (the maximum) in float64 and then stored as float32; the median works
  on the float32 values.  The median of an even count is the mean of the two middle values
  (numpy's rule, computed in float32 as :func:`numpy.median` does).  At the grid's edges the
  window is cut to the grid.
* Ties for the highest point of a cell (same z) go to the point that comes first in the input
  (this only matters for the overhead image's colour).

The median is computed only for valid cells: their windows are gathered into a
``(cells, median**2)`` float32 matrix with +inf for "no data", sorted along each row (numpy's
SIMD sort, which releases the GIL, so chunks run on a thread pool), and the middle of the
``c`` valid values is picked by the per-row count ``c``.

Examples
--------
>>> pts = np.array([[0.0, 0.0, 1.0], [0.005, 0.005, 2.0], [0.025, 0.0, 0.5]])
>>> h = height_map(pts, size_m=0.1, cell_m=0.02, median=0)   # highest point per cell
>>> h.shape, float(h[2, 2]), float(h[2, 3]), bool(np.isnan(h[0, 0]))
((5, 5), 2.0, 0.5, True)
>>> hm = height_map(pts, size_m=0.1, cell_m=0.02, median=3)   # two valid neighbours
>>> float(hm[2, 2]), float(hm[2, 3]), bool(np.isnan(hm[0, 0]))
(1.25, 1.25, True)
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .errors import InputError

__all__ = [
    "GridSpec",
    "dem_and_overhead",
    "fill_gaps",
    "grid_cells",
    "height_map",
    "hillshade",
    "max_grid",
    "median_filter_valid",
    "overhead_image",
]

_CHUNK = 32_768  # valid cells per median chunk: 32768 x 49 float32 = 6.4 MB


@dataclass(frozen=True)
class GridSpec:
    """A square grid centred on the rover: ``n x n`` cells of ``cell_m`` metres."""

    size_m: float
    cell_m: float

    @property
    def n(self) -> int:
        return _cells_per_side(self.size_m, self.cell_m)

    @property
    def half(self) -> float:
        return self.size_m / 2.0

    def geotransform(self, x0: float = 0.0, y0: float = 0.0) -> tuple[float, ...]:
        """GDAL geotransform of the grid when the rover is at ``(x0, y0)`` (map metres)."""
        return (x0 - self.half, self.cell_m, 0.0, y0 + self.half, 0.0, -self.cell_m)


def _cells_per_side(size_m: float, cell_m: float) -> int:
    if not (math.isfinite(size_m) and math.isfinite(cell_m)) or size_m <= 0 or cell_m <= 0:
        raise InputError(f"grid size and cell must be positive, got {size_m} and {cell_m}")
    n = round(size_m / cell_m)
    if n < 1 or abs(n * cell_m - size_m) > 1e-9 * max(size_m, 1.0):
        raise InputError(f"grid size {size_m} m is not a whole number of {cell_m} m cells")
    return int(n)


def _check_points(points: Any) -> npt.NDArray[np.float64]:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points must be an (n, 3) array, got shape {p.shape}")
    return p


def grid_cells(
    points: npt.ArrayLike, size_m: float, cell_m: float
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """Flat cell index ``row * n + col`` of each kept point, and the kept points' indices.

    ``col = floor((x + size_m/2) / cell_m)``, ``row = floor((size_m/2 - y) / cell_m)``; a point
    is kept when both are in ``0 .. n-1`` and its x, y and z are finite.

    Examples
    --------
    >>> flat, kept = grid_cells([[0, 0, 0], [-1, 1, 0], [1, 0, 0], [0, 0, np.nan]], 2.0, 1.0)
    >>> flat.tolist(), kept.tolist()      # (1, 0) is on the east edge: dropped
    ([3, 0], [0, 1])
    """
    p = _check_points(points)
    n = _cells_per_side(size_m, cell_m)
    half = size_m / 2.0
    col = np.floor((p[:, 0] + half) / cell_m)
    row = np.floor((half - p[:, 1]) / cell_m)
    ok = (col >= 0) & (col < n) & (row >= 0) & (row < n) & np.isfinite(p[:, 2])
    kept = np.flatnonzero(ok)  # NaN x/y compare False above, so they are dropped too
    flat = row[kept].astype(np.intp) * n + col[kept].astype(np.intp)
    return flat, kept


def max_grid(
    flat: npt.NDArray[np.intp], z: npt.NDArray[np.float64], n: int, *, winners: bool = False
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.intp] | None]:
    """Per-cell maximum of ``z`` over an ``n x n`` grid (NaN where empty).

    With ``winners``, also the index into ``z`` of the point that won each cell (the first of
    equal maxima; -1 where empty).

    Examples
    --------
    >>> g, w = max_grid(np.array([0, 0, 3]), np.array([1.0, 2.0, 5.0]), 2, winners=True)
    >>> g.tolist(), w.tolist()
    ([[2.0, nan], [nan, 5.0]], [[1, -1], [-1, 2]])
    """
    g = np.full(n * n, -np.inf)
    np.maximum.at(g, flat, z)
    win = None
    if winners:
        cand = np.flatnonzero(z == g[flat])
        w = np.full(n * n, np.iinfo(np.intp).max, dtype=np.intp)
        np.minimum.at(w, flat[cand], cand)
        w[w == np.iinfo(np.intp).max] = -1
        win = w.reshape(n, n)
    g[np.isneginf(g)] = np.nan
    return g.reshape(n, n), win


def _box_count(valid: npt.NDArray[np.bool_], k: int) -> npt.NDArray[np.int32]:
    """Number of valid cells in the k x k window (cut to the grid) around every cell."""
    r = k // 2
    h, w = valid.shape
    s: npt.NDArray[np.int32] = np.zeros((h + 2 * r + 1, w + 2 * r + 1), dtype=np.int32)
    s[r + 1:r + 1 + h, r + 1:r + 1 + w] = valid
    s = s.cumsum(0, dtype=np.int32).cumsum(1, dtype=np.int32)
    return (s[k:, k:] - s[:-k, k:] - s[k:, :-k] + s[:-k, :-k]).astype(np.int32)


def median_filter_valid(
    grid: npt.ArrayLike, size: int = 7, *, workers: int | None = None, chunk: int = _CHUNK
) -> npt.NDArray[np.float32]:
    """NaN-aware ``size x size`` median over the valid neighbours of each valid cell.

    For a valid cell with the ``c`` valid values ``v_(0) <= ... <= v_(c-1)`` in its window
    (cut to the grid), the output is ``v_(c//2)`` for odd ``c`` and
    ``(v_(c/2-1) + v_(c/2)) / 2`` (float32) for even ``c``; NaN cells stay NaN.  Paper
    section III.A: "a 7 by 7 pixel median filter over the map".

    ``workers`` threads (default: the CPU count, at most 8) sort chunks of ``chunk`` cells.

    Examples
    --------
    >>> g = np.ones((5, 5), np.float32); g[2, 2] = 100.0; g[0, 0] = np.nan
    >>> m = median_filter_valid(g, 3)
    >>> float(m[2, 2]), bool(np.isnan(m[0, 0])), m.dtype.name
    (1.0, True, 'float32')
    """
    if size < 1 or size % 2 == 0:
        raise InputError(f"median window must be a positive odd number, got {size}")
    g = np.asarray(grid, dtype=np.float32)
    if g.ndim != 2:
        raise InputError(f"grid must be 2-D, got shape {g.shape}")
    valid = ~np.isnan(g)
    out = np.full(g.shape, np.nan, dtype=np.float32)
    rr, cc = np.nonzero(valid)
    m = rr.size
    if m == 0 or size == 1:
        out[valid] = g[valid]
        return out
    r = size // 2
    h, w = g.shape
    wp = w + 2 * r
    pad = np.full((h + 2 * r, wp), np.inf, dtype=np.float32)
    pad[r:r + h, r:r + w] = np.where(valid, g, np.inf)
    pflat = pad.ravel()
    counts = _box_count(valid, size)[rr, cc]
    # Flat offsets of the window's cells from its north-west corner in the padded grid.
    offs = (np.arange(size)[:, None] * wp + np.arange(size)[None, :]).ravel().astype(np.intp)
    base = rr.astype(np.intp) * wp + cc  # window NW corner == the cell shifted by -r, -r
    res = np.empty(m, dtype=np.float32)

    chunk = max(1, int(chunk))

    def run(a: int) -> None:
        b = min(a + chunk, m)
        win = pflat[base[a:b, None] + offs[None, :]]
        win.sort(axis=1)
        c = counts[a:b]
        ar = np.arange(b - a)
        lo = win[ar, (c - 1) // 2]
        hi = win[ar, c // 2]
        res[a:b] = np.where(lo == hi, lo, (lo + hi) * np.float32(0.5))

    starts = range(0, m, chunk)
    nw = workers if workers is not None else min(os.cpu_count() or 1, 8)
    if nw <= 1 or m <= chunk:
        for a in starts:
            run(a)
    else:
        with ThreadPoolExecutor(nw) as ex:
            list(ex.map(run, starts))
    out[rr, cc] = res
    return out


def height_map(
    points: npt.ArrayLike, size_m: float = 30.0, cell_m: float = 0.02, median: int | None = 7
) -> npt.NDArray[np.float32]:
    """The Navcam DEM of paper section III.A: highest point per cell, then a median filter.

    ``points`` is ``(n, 3)`` ``x east, y north, z up`` relative to the rover.  Returns an
    ``(N, N)`` float32 array, ``N = size_m / cell_m`` (1500 by default), NaN for no data.
    ``median`` is the odd window side (7); ``0``/``None`` skips the filter.  See the module
    docstring for the exact cell and edge rules.

    Examples
    --------
    >>> pts = np.array([[x, y, 0.0] for x in np.arange(-0.1, 0.1, 0.02)
    ...                 for y in np.arange(-0.09, 0.1, 0.02)] + [[0.01, 0.01, 5.0]])
    >>> h = height_map(pts, size_m=0.2, cell_m=0.02)
    >>> float(np.nanmax(h)), int(np.isnan(h).sum())       # the spike is gone, no holes
    (0.0, 0)
    """
    p = _check_points(points)
    n = _cells_per_side(size_m, cell_m)
    flat, kept = grid_cells(p, size_m, cell_m)
    g, _ = max_grid(flat, p[kept, 2], n)
    g32 = g.astype(np.float32)
    if not median or median == 1:
        return g32
    return median_filter_valid(g32, int(median))


def _intensity_u8(intensity: Any, n: int) -> npt.NDArray[np.uint8]:
    """Intensities as uint8: uint8 kept, floats in [0, 1] scaled by 255, other ints by range."""
    a = np.asarray(intensity)
    if a.shape[0] != n or a.ndim not in (1, 2) or (a.ndim == 2 and a.shape[1] not in (3, 4)):
        raise InputError(f"intensity must be ({n},) or ({n}, 3), got shape {a.shape}")
    if a.dtype == np.uint8:
        return a
    if np.issubdtype(a.dtype, np.integer):
        hi = float(np.iinfo(a.dtype).max)
        return np.clip(np.rint(a.astype(np.float64) * (255.0 / hi)), 0, 255).astype(np.uint8)
    f = np.nan_to_num(a.astype(np.float64), nan=0.0)
    return np.clip(np.rint(f * 255.0), 0, 255).astype(np.uint8)


def _overhead_from(
    p: npt.NDArray[np.float64], inten: npt.NDArray[np.uint8], size_m: float, cell_m: float
) -> npt.NDArray[np.uint8]:
    n = _cells_per_side(size_m, cell_m)
    flat, kept = grid_cells(p, size_m, cell_m)
    z = p[kept, 2]
    g = np.full(n * n, -np.inf)
    np.maximum.at(g, flat, z)
    cand = np.flatnonzero(z == g[flat])  # the highest point(s) of every occupied cell
    del g
    cells = flat[cand]
    big = np.iinfo(np.int64).max
    w = np.full(n * n, big, dtype=np.int64)
    np.minimum.at(w, cells, cand)  # first of equal maxima
    src = kept[w[cells]]  # every candidate of a cell names the same winner
    bands = 2 if inten.ndim == 1 else 4
    img = np.zeros((n * n, bands), dtype=np.uint8)
    if bands == 2:
        img[cells, 0] = inten[src]
    else:
        img[cells, :3] = inten[src][:, :3]
    img[cells, -1] = 255
    return img.reshape(n, n, bands)


def overhead_image(
    points: npt.ArrayLike, intensity: npt.ArrayLike, size_m: float = 30.0, cell_m: float = 0.01
) -> npt.NDArray[np.uint8]:
    """The overhead (orthographic, top-down) image of a point cloud.

    Each cell (same rules as :func:`height_map`, 1 cm by default) takes the intensity of the
    point that won it (the highest point of the cell).  ``intensity`` is ``(n,)`` (uint8, or
    float in [0, 1]; other integer types are scaled from their full range) giving an
    ``(N, N, 2)`` grey + alpha uint8 image, or ``(n, 3)`` RGB giving ``(N, N, 4)`` RGBA.
    Alpha is 0 where there is no data, 255 elsewhere.

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0, 1.0], [0.001, -0.001, 2.0]])
    >>> img = overhead_image(pts, np.array([10, 20], np.uint8), size_m=0.04, cell_m=0.01)
    >>> img.shape, img[2, 2].tolist(), img[0, 0].tolist()
    ((4, 4, 2), [20, 255], [0, 0])
    """
    p = _check_points(points)
    return _overhead_from(p, _intensity_u8(intensity, p.shape[0]), size_m, cell_m)


def dem_and_overhead(
    points: npt.ArrayLike,
    intensity: npt.ArrayLike,
    size_m: float = 30.0,
    dem_cell_m: float = 0.02,
    image_cell_m: float = 0.01,
    median: int | None = 7,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]:
    """:func:`height_map` and :func:`overhead_image` of one cloud, validating it once.

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0, 1.0]])
    >>> d, im = dem_and_overhead(pts, [0.5], size_m=0.04, dem_cell_m=0.02, image_cell_m=0.01)
    >>> d.shape, im.shape, float(d[1, 1]), im[2, 2].tolist()
    ((2, 2), (4, 4, 2), 1.0, [128, 255])
    """
    p = _check_points(points)
    inten = _intensity_u8(intensity, p.shape[0])
    with ThreadPoolExecutor(1) as ex:
        fut = ex.submit(_overhead_from, p, inten, size_m, image_cell_m)
        dem = height_map(p, size_m, dem_cell_m, median)
        img = fut.result()
    return dem, img


def hillshade(
    dem: npt.ArrayLike, cell_m: float, *, azimuth_deg: float = 315.0, altitude_deg: float = 45.0
) -> npt.NDArray[np.uint8]:
    """A hillshade (0-255, 0 where the DEM or a neighbour is NaN) of a north-up DEM.

    Horn's 3 x 3 gradient (as ``gdaldem hillshade``); the shade is the cosine between the
    surface normal ``(-dz/dx, -dz/dy, 1)`` and the direction of the sun (azimuth clockwise
    from north, altitude above the horizon), clipped to [0, 1] and scaled to 1..255 (0 is
    nodata: the cell or one of its 8 neighbours is NaN).

    Examples
    --------
    >>> flat = np.zeros((4, 4), np.float32)
    >>> int(hillshade(flat, 0.02)[1, 1])                # sin(45 deg) * 254 + 1
    181
    """
    z = np.asarray(dem, dtype=np.float64)
    p = np.pad(z, 1, mode="edge")
    # Horn's 3x3 kernel; rows grow southward, so dz/dy (north) = -(rows difference).
    a, b, c = p[:-2, :-2], p[:-2, 1:-1], p[:-2, 2:]
    d, f = p[1:-1, :-2], p[1:-1, 2:]
    g, h, i = p[2:, :-2], p[2:, 1:-1], p[2:, 2:]
    dzdx = ((c + 2 * f + i) - (a + 2 * d + g)) / (8 * cell_m)
    dzdy = ((a + 2 * b + c) - (g + 2 * h + i)) / (8 * cell_m)
    alt, az = np.radians(altitude_deg), np.radians(azimuth_deg)
    # Unit normal (-dz/dx, -dz/dy, 1)/norm dotted with the unit vector towards the sun.
    sun = (np.sin(az) * np.cos(alt), np.cos(az) * np.cos(alt), np.sin(alt))
    shade = (sun[2] - dzdx * sun[0] - dzdy * sun[1]) / np.sqrt(1.0 + dzdx**2 + dzdy**2)
    out = np.clip(shade, 0, 1) * 254 + 1
    bad = ~np.isfinite(out) | np.isnan(z)  # Horn's kernel does not use the centre cell
    return np.where(bad, 0, np.rint(np.nan_to_num(out))).astype(np.uint8)


def fill_gaps(img: npt.ArrayLike, levels: int = 4) -> npt.NDArray[np.uint8]:
    """Fill the sampling gaps of an overhead image from its own coarser levels.

    Far from the rover a Navcam cloud samples the ground more sparsely than 1 cm (the pixel
    footprint grows with range), so a 1 cm overhead image is a scatter of specks that a map
    draws as a faint haze.  For k = 1 .. ``levels``, each ``2**k`` x ``2**k`` block with at least
    one valid pixel has the mean colour of its valid pixels; every still-empty pixel takes the
    value of the finest such block that contains it.  Gaps narrower than about ``2**levels``
    pixels (16 cm at 1 cm) are filled; wider holes (under the rover, rock shadows, the mast's
    blind wedge) stay transparent, and valid pixels are never changed.  The DEM itself
    (:func:`height_map`) keeps every hole: this is for the picture only (paper III.A, Fig. 4).

    ``img`` is (h, w, c) uint8 with alpha last (grey+alpha or RGBA); returns a new array.

    Computed coarse to fine: the counts and colour sums of level ``k`` are the 2 x 2 block
    sums of level ``k - 1`` (exact integers, so the means are those of the valid pixels of
    each ``2**k`` block); from the coarsest level down, a block without valid pixels takes
    its parent's value, so every empty pixel reads the finest block with data above it in
    one 2 x 2 expansion.

    Examples
    --------
    >>> a = np.zeros((8, 8, 2), np.uint8)
    >>> a[::2, ::2] = (100, 255)                      # a speck every other pixel
    >>> b = fill_gaps(a, levels=1)
    >>> int((b[..., 1] == 255).sum()), int(b[1, 1, 0])
    (64, 100)
    >>> c = np.zeros((8, 8, 2), np.uint8); c[0, 0] = (50, 255)
    >>> int((fill_gaps(c, levels=1)[..., 1] > 0).sum())   # only the speck's own 2x2 block
    4
    """
    a = np.asarray(img, dtype=np.uint8)
    h, w, nb = a.shape
    valid = a[..., -1] > 0
    if levels < 1 or a.size == 0:
        return a.copy()
    # Block counts and colour sums of levels 1 .. levels, each from the one below (exact
    # integers: at most 4**levels * 255).
    cnt: npt.NDArray[Any] = valid.astype(np.uint16 if levels <= 4 else np.uint32)
    tot: npt.NDArray[Any] = (a[..., :-1] * valid[..., None]).astype(cnt.dtype)
    pyramid = []
    for _ in range(levels):
        cnt, tot = _block_sums(cnt), _block_sums(tot)
        pyramid.append((cnt, tot))
    # Coarsest to finest: a block without data takes its parent's value, which is already
    # the value of the finest block with data above it (none: alpha 0).
    fill: npt.NDArray[np.uint8] | None = None
    for cnt, tot in reversed(pyramid):
        has = cnt > 0
        mean = np.empty((*cnt.shape, nb), np.uint8)
        mean[..., :-1] = np.round(tot / np.maximum(cnt, 1).astype(np.int64)[..., None]
                                  ).clip(0, 255)
        mean[..., -1] = 255 * has
        if fill is not None:
            np.copyto(mean, _repeat2(fill, *cnt.shape), where=~has[..., None])
        fill = mean
    assert fill is not None
    up = _repeat2(fill, h, w)
    take = ~valid & (up[..., -1] > 0)
    if nb in (2, 4) and a.flags.c_contiguous:  # whole pixels as one uint16 / uint32
        px = np.uint16 if nb == 2 else np.uint32
        out = np.where(take, up.view(px)[..., 0], a.view(px)[..., 0])
        return np.ascontiguousarray(out[..., None].view(np.uint8))
    out = a.copy()
    out[take] = up[take]
    return out


def _block_sums(a: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """Sums over 2 x 2 blocks of the first two axes (zero-padded to even sides)."""
    h, w = a.shape[:2]
    if h % 2 or w % 2:
        a = np.pad(a, ((0, h % 2), (0, w % 2)) + ((0, 0),) * (a.ndim - 2))
    out: npt.NDArray[Any] = a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2]
    return out


def _repeat2(a: npt.NDArray[np.uint8], h: int, w: int) -> npt.NDArray[np.uint8]:
    """Each cell of ``a`` repeated over a 2 x 2 block, cut to ``h x w``."""
    r, c = np.arange(h) // 2, np.arange(w) // 2
    return a.take(r, axis=0).take(c, axis=1)
