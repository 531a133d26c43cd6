"""The culling loop of one overlay plan, compiled with numba (paper, section III.C).

:func:`~.plan.plan_tile` decides, top-most first, which candidate mosaic tiles to draw in a
map tile (:mod:`.cull` gives the maths: tile ``T`` is drawn iff ``E_k(M_T \\ C)`` is
non-empty, ``C`` the sure masks of the tiles drawn so far, ``E_k`` the erosion by a ``k x k``
square; stop once ``C`` covers the map tile).  In Python that loop cost 1.7 ms per cold plan
(``benchmarks/team.py``'s 137 map tiles), nearly all of it interpreter overhead spread over
some 140 candidates; :func:`cull` runs the same loop as machine code, 0.16 ms, without the
interpreter lock (``nogil``).  The Python loop stays as the reference and the fallback
(sources without ``for_mosaic``, and while the kernel is not compiled yet).

**Same decisions, bit for bit** (tests/overlay/test_kernel.py).  Every float is made by the
Python loop's operations in its order (IEEE ``+ - * /``, ``floor`` and ``ceil`` are the same
in numba), except Python's correctly rounded ``round(x, 9)`` of the tile edges, which numba
does not reproduce in ties: the edges come in precomputed (:func:`level_part`).  Per
candidate ``(mx, my)`` of a mosaic with tile edges ``X[mx]``, ``Y[my]``, in map tile ``(bx0,
by0, bx1, by1)`` of ``L x L`` pixels of ``m`` metres: ``col = (X[mx] - bx0) / m``, ``size =
(X[mx + 1] - X[mx]) / m``, ``row = (by1 - Y[my]) / m``; its window is the map pixels ``[j0,
j1)`` with ``j0 = max(0, ceil(o - 1/2 - 1e-9))``, ``j1 = min(L, ceil(o + size - 1/2 -
1e-9))`` per axis (``o``: ``row`` or ``col``); map pixel ``j`` reads cell ``floor(((j + 1/2) -
o) * (n / size))`` clamped to ``[0, n - 1]`` of an ``n``-cell mask (:func:`~.cull.sample_indices`).
A window with no pixel left uncovered is skipped before its mask is read.

**Bitmaps.**  The pixels not covered yet ``F``, a tile's sampled mask ``X`` and its new
pixels ``N = X & F`` are ``(L, ceil(L / 64))`` arrays of ``uint64``: bit ``b`` of word ``w``
of row ``r`` is map pixel ``(r, 64 w + b)`` (a 256 px row is 4 words; bits past the map tile
stay 0); the masks are rows of such words too (:meth:`~.cache.MosaicMasks.words`).  When a
window's cells advance by ``2**m`` per pixel (``m = 0``: one to one) a word of ``X`` is a
64-bit chunk of the mask row taken at a bit offset with every ``2**m``-th bit kept; when each
cell spans ``2**m`` pixels, the chunk's bits each repeated ``2**m`` times; other samplings
are read cell by cell.  Words where ``F`` is 0 are not read at all (``N`` is 0 there whatever
the mask, and ``F &= ~S`` changes nothing).  ``E_k(N)`` is separable, as in
:func:`~.cull.has_block_bits`: ``H(r, c) = AND_{d=-b..a} N(r, c + d)``, then the same along
the columns, ``b = k // 2``, ``a = k - 1 - b``; pixels past the map tile's edges count as
set, pixels of the map tile outside the window as unset.  A drawn tile does ``F &= ~S`` (its
sure mask ``S``, ``N`` when that is its may mask); the plan is done when ``F`` is empty.

**Calling it.**  A plan passes its hits as two tables, one row per mosaic (:data:`F_COLUMNS`,
:data:`I_COLUMNS`, :class:`HitTable`), which give the arrays of tile edges, tile rows and
mask words by address: numba takes a variable number of arrays only as a typed list, which
costs microseconds per element to build from Python, or as a tuple, compiled anew for every
length.  Whoever calls holds the arrays meanwhile.  A mosaic whose masks are not known yet
stops the loop at its first uncovered tile (:data:`UNKNOWN`), exactly where the Python loop
asks its source; the caller asks and calls again from that mosaic, which nothing has touched
yet.  Compiled once (about 7 s) into numba's cache beside this file (``cache=True``); a
process then loads it in about 0.6 s, numba's import included (:func:`~.plan.warm_kernel`).
A server's first compilation runs in a child process (:func:`~.plan.warm_kernel_soon`):
LLVM holds the interpreter lock for seconds at a time, which would stall every request.
"""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Callable, Sequence
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

from .index import Bounds, MosaicIndex, PlacedMosaic, ZChoice, round9

F = TypeVar("F", bound=Callable[..., Any])

F_COLUMNS = ("s", "x0", "y1")
"""The float64 table of a plan's hits: the level's tile span and placed top-left corner."""
I_COLUMNS = ("mz", "nx", "ny", "edges", "state", "rows", "rows_nx", "rows_ny", "may", "sure",
             "sure_row", "cells", "n_may", "n_sure")
"""The int64 table: level, tile columns and rows, the address of the float64 tile edges
(``nx + 1`` then ``ny``, :meth:`~.index.PlacedMosaic.edges`); the mask state, the address of
the int32 ``(rows_ny, rows_nx)`` mask rows of the level's tiles
(:meth:`~.cache.MosaicMasks.levels`), those of the ``(n_may, cells, ceil(cells / 64))`` may
and ``(n_sure, ...)`` sure words and of the int32 ``sure_row``
(:meth:`~.cache.MosaicMasks.words`)."""
(MZ, NX, NY, EDGES, STATE, ROWS, ROWS_NX, ROWS_NY, MAY, SURE, SURE_ROW, CELLS, N_MAY,
 N_SURE) = range(len(I_COLUMNS))
UNKNOWN, LOADED, NO_MASKS, USED = 0, 1, 2, 3
"""Mask states of a hit: not asked for yet; known; none (no pyramid: nothing drawn); known
and reached by the loop (what the Python path would have asked the source for)."""
N_OUT, FED, DONE, EARLY, CANDIDATES, COUNTED = range(6)
"""The int64 ``state`` of a plan across calls."""
FINISHED, NEED_ROOM = -1, -2
"""What :func:`cull` returns besides a hit whose masks it needs."""
OUT_ROWS = 1024
"""Drawn tiles a plan makes room for at first (:data:`NEED_ROOM`: as many as candidates)."""


def _jit(fn: F) -> F:
    return cast(F, numba.njit(nogil=True, cache=True)(fn))


def _at_typer(typingctx: Any, address: Any, like: Any) -> Any:
    """``_at(address, like)``: the int64 ``address`` as a pointer to values of ``like``'s
    type (for ``carray``)."""
    sig = cast(Any, types).CPointer(like)(address, like)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return sig, codegen


_at: Any = intrinsic(_at_typer)
_carray: Any = cast(Any, numba).carray


@_jit
def _word(w: int, lo: int, hi: int) -> np.uint64:
    """The bits of word ``w`` standing for columns ``[lo, hi)``."""
    a = max(lo - 64 * w, 0)
    b = min(hi - 64 * w, 64)
    if b <= a:
        return np.uint64(0)
    if b - a == 64:
        return ~np.uint64(0)
    return ((np.uint64(1) << np.uint64(b - a)) - np.uint64(1)) << np.uint64(a)


@_jit
def _funnel(lo: np.uint64, hi: np.uint64, b: int) -> np.uint64:
    """Bits ``b .. b + 63`` of the 128-bit ``hi:lo``."""
    if b == 0:
        return lo
    return (lo >> np.uint64(b)) | (hi << np.uint64(64 - b))


@_jit
def _compress(x: np.uint64, m: int) -> np.uint64:
    """Bits ``0, 2**m, 2 * 2**m, ...`` of ``x`` as its low ``64 >> m`` bits."""
    for _ in range(m):
        x &= np.uint64(0x5555555555555555)
        x = (x | (x >> np.uint64(1))) & np.uint64(0x3333333333333333)
        x = (x | (x >> np.uint64(2))) & np.uint64(0x0F0F0F0F0F0F0F0F)
        x = (x | (x >> np.uint64(4))) & np.uint64(0x00FF00FF00FF00FF)
        x = (x | (x >> np.uint64(8))) & np.uint64(0x0000FFFF0000FFFF)
        x = (x | (x >> np.uint64(16))) & np.uint64(0x00000000FFFFFFFF)
    return x


@_jit
def _spread(x: np.uint64, m: int) -> np.uint64:
    """Each of the low ``64 >> m`` bits of ``x`` repeated ``2**m`` times."""
    x &= (np.uint64(1) << np.uint64(64 >> m)) - np.uint64(1) if m else ~np.uint64(0)
    for _ in range(m):
        x = (x | (x << np.uint64(16))) & np.uint64(0x0000FFFF0000FFFF)
        x = (x | (x << np.uint64(8))) & np.uint64(0x00FF00FF00FF00FF)
        x = (x | (x << np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
        x = (x | (x << np.uint64(2))) & np.uint64(0x3333333333333333)
        x = (x | (x << np.uint64(1))) & np.uint64(0x5555555555555555)
        x |= x << np.uint64(1)
    return x


@_jit
def _cells(n: int, offset: float, size: float, j0: int, j1: int, out: np.ndarray
           ) -> tuple[int, int, int]:
    """The cells map pixels ``[j0, j1)`` read (:func:`~.cull.sample_indices`) into ``out``,
    and their pattern ``(kind, m, phase)``: kind 1, ``out[t] = out[0] + 2**m t`` (every
    ``2**m``-th cell, ``m <= 6``); kind 2, ``out[t] = out[0] + ((t + phase) >> m)`` (each cell
    ``2**m`` times, ``1 <= m <= 6``); kind 0, anything else."""
    sc = n / size
    for j in range(j0, j1):
        out[j - j0] = max(min(math.floor(((j + 0.5) - offset) * sc), n - 1), 0)
    length = j1 - j0
    if length < 2:
        return 1, 0, 0
    d = out[1] - out[0]
    if d > 0:
        m = 0
        while m <= 6 and (1 << m) != d:
            m += 1
        if m > 6:
            return 0, 0, 0
        for t in range(2, length):
            if out[t] - out[t - 1] != d:
                return 0, 0, 0
        return 1, m, 0
    t1 = 1  # replicated cells: runs of 2**m equal cells, the first one shorter by ``phase``
    while t1 < length and out[t1] == out[0]:
        t1 += 1
    t2 = t1 + 1
    while t2 < length and out[t2] == out[t1]:
        t2 += 1
    if t2 >= length:
        return 0, 0, 0
    r = t2 - t1
    m = 1
    while m <= 6 and (1 << m) != r:
        m += 1
    if m > 6 or t1 > r:
        return 0, 0, 0
    phase = r - t1
    for t in range(length):
        if out[t] != out[0] + ((t + phase) >> m):
            return 0, 0, 0
    return 2, m, phase


@_jit
def _sample(src: np.ndarray, rows: np.ndarray, cols: np.ndarray, pattern: tuple[int, int, int],
            r0: int, r1: int, c0: int, c1: int, free: np.ndarray, mask: np.ndarray,
            last: np.ndarray, out: np.ndarray) -> None:
    """Rows ``[r0, r1)`` of ``out`` (words ``c0 >> 6 .. (c1 - 1) >> 6``): map pixel ``(r, c)``
    of the window is cell ``(rows[r - r0], cols[c - c0])`` of the mask words ``src``, ``mask``
    the window's bits per word; only where ``free`` has a pixel (elsewhere 0: what is
    covered stays so whatever the mask).  ``last`` (per word) is scratch: a word is copied
    from the last row that read the same cell row.

    ``pattern``: that of ``cols`` (:func:`_cells`): a 64-bit chunk of the cell row read at a
    bit offset gives every ``2**m``-th cell by :func:`_compress`, or each cell ``2**m`` times
    by :func:`_spread`; other patterns are read cell by cell.  (Helpers take no arrays: a
    call passing one costs two reference counts, more than the work.)"""
    kind, m, phase = pattern
    nw = src.shape[1]
    w0, w1 = c0 >> 6, (c1 - 1) >> 6
    a = cols[0]
    for w in range(w0, w1 + 1):
        last[w] = -1
    for r in range(r0, r1):
        cell = rows[r - r0]
        for w in range(w0, w1 + 1):
            if free[r, w] == 0:
                out[r, w] = 0
                continue
            if last[w] >= 0 and rows[last[w] - r0] == cell:
                out[r, w] = out[last[w], w]
                continue
            last[w] = r
            v = np.uint64(0)
            if kind == 0:
                for c in range(max(c0, 64 * w), min(c1, 64 * w + 64)):
                    k = cols[c - c0]
                    if (src[cell, k >> 6] >> np.uint64(k & 63)) & np.uint64(1):
                        v |= np.uint64(1) << np.uint64(c - 64 * w)
                out[r, w] = v
                continue
            u = 64 * w - c0 + phase
            for k in range((1 << m) if kind == 1 else 1):
                off = a + (64 * w - c0) * (1 << m) + 64 * k if kind == 1 else a + (u >> m)
                q, b = off >> 6, off & 63
                lo = src[cell, q] if 0 <= q < nw else np.uint64(0)
                hi = src[cell, q + 1] if 0 <= q + 1 < nw else np.uint64(0)
                chunk = _funnel(lo, hi, b)
                if kind == 1:
                    v |= _compress(chunk, m) << np.uint64(k * (64 >> m))
                else:  # pixel c reads cell a + ((c - c0 + phase) >> m)
                    par = u & ((1 << m) - 1)
                    v = _spread(chunk, m)
                    if par:
                        v = (v >> np.uint64(par)) | (_spread(chunk >> np.uint64(64 >> m), m)
                                                     << np.uint64(64 - par))
            out[r, w] = v & mask[w]


@_jit
def _has_block(new: np.ndarray, r0: int, r1: int, w0: int, w1: int, k: int,
               edges: np.ndarray, h: np.ndarray) -> bool:
    """Whether ``E_k(N)`` is non-empty, ``N`` being ``new`` in rows ``[r0, r1)`` and words
    ``[w0, w1]`` and 0 elsewhere in the map tile, pixels past its edges set
    (:func:`~.cull.has_block_bits`); ``edges[0, d]``/``edges[1, d]``: the columns ``>= width -
    d`` and ``< d``; ``h`` is scratch.  ``k <= 64``."""
    height = new.shape[0]
    before = k // 2
    after = k - 1 - before
    some = False
    for r in range(r0, r1):
        for w in range(w0, w1 + 1):
            x = new[r, w]
            if x:
                nxt = new[r, w + 1] if w < w1 else np.uint64(0)
                prv = new[r, w - 1] if w > w0 else np.uint64(0)
                for d in range(1, after + 1):
                    x &= (new[r, w] >> np.uint64(d)) | (nxt << np.uint64(64 - d)) | edges[0, d, w]
                for d in range(1, before + 1):
                    x &= (new[r, w] << np.uint64(d)) | (prv >> np.uint64(64 - d)) | edges[1, d, w]
                some = some or x != 0
            h[r, w] = x
    if not some:
        return False
    for r in range(r0, r1):
        for w in range(w0, w1 + 1):
            x = h[r, w]
            d = 1
            while x and d <= after:
                if r + d < height:
                    x = x & h[r + d, w] if r + d < r1 else np.uint64(0)
                d += 1
            d = 1
            while x and d <= before:
                if r - d >= 0:
                    x = x & h[r - d, w] if r - d >= r0 else np.uint64(0)
                d += 1
            if x:
                return True
    return False


@_jit
def _tile_range(s: float, x0: float, y1: float, nx: int, ny: int, bx0: float, by0: float,
                bx1: float, by1: float) -> tuple[int, int, int, int]:
    """:func:`~.index.mosaic_tile_range`, the same operations on the same floats."""
    return (max(0, math.floor((bx0 - x0) / s + 1e-9)),
            min(nx - 1, math.ceil((bx1 - x0) / s - 1e-9) - 1),
            max(0, math.floor((y1 - by1) / s + 1e-9)),
            min(ny - 1, math.ceil((y1 - by0) / s - 1e-9) - 1))


@_jit
def _feed(may: np.ndarray, sure: np.ndarray, rows: np.ndarray, cols: np.ndarray,
          pattern: tuple[int, int, int], r0: int, r1: int, c0: int, c1: int, k: int,
          free: np.ndarray, live: np.ndarray, scratch: np.ndarray, edges: np.ndarray,
          mask: np.ndarray, last: np.ndarray) -> bool:
    """Whether to draw a tile of may mask ``may`` (and sure mask ``sure``; none: ``may``
    itself) whose window is rows ``[r0, r1)`` and columns ``[c0, c1)`` reading cells
    ``rows`` x ``cols`` (:func:`_sample`, which reads only where ``free`` has pixels: ``N = X
    & F`` and ``F &= ~S`` need no more); when drawn, ``free`` and ``live`` (each row's OR of
    ``free``) are updated."""
    w0, w1 = c0 >> 6, (c1 - 1) >> 6
    new, h, x = scratch[0], scratch[1], scratch[2]
    _sample(may, rows, cols, pattern, r0, r1, c0, c1, free, mask, last, new)
    some = False
    for r in range(r0, r1):
        for w in range(w0, w1 + 1):
            v = new[r, w] & free[r, w]
            new[r, w] = v
            if v:
                some = True
    if not some or (k > 1 and not _has_block(new, r0, r1, w0, w1, k, edges, h)):
        return False
    if sure.shape[0]:  # the sure mask differs: it is what the tile covers
        _sample(sure, rows, cols, pattern, r0, r1, c0, c1, free, mask, last, x)
    else:  # the may mask is sure: the tile covers N
        x = new
    for r in range(r0, r1):
        if live[r] == 0:
            continue
        acc = np.uint64(0)
        for w in range(free.shape[1]):
            if w0 <= w <= w1:
                free[r, w] &= ~x[r, w]
            acc |= free[r, w]
        live[r] = acc
    return True


@_jit
def cull(hf: np.ndarray, hi: np.ndarray, bx0: float, by0: float, bx1: float, by1: float,
         mres: float, erosion: int, free: np.ndarray, scratch: np.ndarray, out: np.ndarray,
         state: np.ndarray, start: int) -> int:
    """Cull the hits ``start, start - 1, ..., 0`` (rows of ``hf``/``hi``, top-most last) into
    the square map tile ``(bx0, by0, bx1, by1)`` at ``mres`` metres per pixel with ``k =
    erosion <= 64``; ``free`` is ``F`` (updated), ``scratch`` three more bitmaps, ``out`` gets
    ``(hit, mx, my)`` per drawn tile, ``state`` the counters.  Returns :data:`FINISHED`,
    :data:`NEED_ROOM` (``out`` has fewer rows than ``state[CANDIDATES]``; nothing done) or
    the hit whose masks are needed (:data:`UNKNOWN`)."""
    height, nw = free.shape
    width = height
    if state[COUNTED] == 0:
        total = 0
        for h in range(hi.shape[0]):
            mx0, mx1, my0, my1 = _tile_range(hf[h, 0], hf[h, 1], hf[h, 2], hi[h, NX], hi[h, NY],
                                             bx0, by0, bx1, by1)
            total += max(0, mx1 - mx0 + 1) * max(0, my1 - my0 + 1)
        state[CANDIDATES] = total
        state[COUNTED] = 1
    if out.shape[0] < state[CANDIDATES]:
        return NEED_ROOM
    rows = np.empty(height, np.int64)
    cols = np.empty(width, np.int64)
    mask = np.empty(nw, np.uint64)
    live = np.empty(height, np.uint64)
    last = np.empty(nw, np.int64)
    n_live = 0
    for r in range(height):
        acc = np.uint64(0)
        for w in range(nw):
            acc |= free[r, w]
        live[r] = acc
        n_live += acc != 0
    edges = np.zeros((2, max(erosion, 1), nw), np.uint64)
    for d in range(1, erosion):
        for w in range(nw):
            edges[0, d, w] = _word(w, width - d, width)
            edges[1, d, w] = _word(w, 0, d)
    nosure = np.zeros((0, nw), np.uint64)
    n_out = state[N_OUT]
    for h in range(start, -1, -1):
        if n_live == 0:
            state[EARLY] = 1
            break
        nx, ny = hi[h, NX], hi[h, NY]
        mx0, mx1, my0, my1 = _tile_range(hf[h, 0], hf[h, 1], hf[h, 2], nx, ny,
                                         bx0, by0, bx1, by1)
        if mx1 < mx0 or my1 < my0:
            continue
        edges_xy = _carray(_at(hi[h, EDGES], np.float64(0)), (nx + 1 + ny,))
        ex, ey = edges_xy[: nx + 1], edges_xy[nx + 1:]
        for my in range(my1, my0 - 1, -1):
            row = (by1 - ey[my]) / mres
            for mx in range(mx1, mx0 - 1, -1):
                if n_live == 0:
                    state[EARLY] = 1
                    state[N_OUT] = n_out
                    state[DONE] = 1
                    return FINISHED
                col = (ex[mx] - bx0) / mres
                size = (ex[mx + 1] - ex[mx]) / mres
                r0 = max(0, math.ceil(row - 0.5 - 1e-9))
                r1 = min(height, math.ceil(row + size - 0.5 - 1e-9))
                c0 = max(0, math.ceil(col - 0.5 - 1e-9))
                c1 = min(width, math.ceil(col + size - 0.5 - 1e-9))
                if r1 <= r0 or c1 <= c0:
                    continue
                w0, w1 = c0 >> 6, (c1 - 1) >> 6
                for w in range(w0, w1 + 1):
                    mask[w] = _word(w, c0, c1)
                uncovered = False
                for r in range(r0, r1):
                    if live[r]:
                        for w in range(w0, w1 + 1):
                            if free[r, w] & mask[w]:
                                uncovered = True
                                break
                        if uncovered:
                            break
                if not uncovered:
                    continue  # the Python path's culler.hidden: its mask is not even read
                if hi[h, STATE] == UNKNOWN:
                    state[N_OUT] = n_out
                    return h
                if hi[h, STATE] == NO_MASKS:
                    continue
                hi[h, STATE] = USED
                if my >= hi[h, ROWS_NY] or mx >= hi[h, ROWS_NX]:
                    continue  # no tile file
                i = _carray(_at(hi[h, ROWS], np.int32(0)),
                                 (hi[h, ROWS_NY], hi[h, ROWS_NX]))[my, mx]
                if i < 0:
                    continue
                state[FED] += 1
                n, cw, n_may = hi[h, CELLS], (hi[h, CELLS] + 63) // 64, hi[h, N_MAY]
                may = _carray(_at(hi[h, MAY], np.uint64(0)), (n_may, n, cw))
                j = _carray(_at(hi[h, SURE_ROW], np.int32(0)), (n_may,))[i]
                sure = _carray(_at(hi[h, SURE], np.uint64(0)), (hi[h, N_SURE], n, cw))
                pattern = _cells(n, col, size, c0, c1, cols)
                _cells(n, row, size, r0, r1, rows)
                if _feed(may[i], sure[j] if j >= 0 else nosure, rows, cols, pattern,
                         r0, r1, c0, c1, erosion, free, live, scratch, edges, mask, last):
                    out[n_out, 0] = h
                    out[n_out, 1] = mx
                    out[n_out, 2] = my
                    n_out += 1
                    n_live = 0
                    for r in range(height):
                        n_live += live[r] != 0
    state[N_OUT] = n_out
    state[DONE] = n_live == 0
    return FINISHED


# -- the Python side: tables of a plan's hits, and the plan ------------------------------------


class HitTable:
    """:func:`cull`'s rows for the mosaics of one index at one map resolution and level
    choice, for one mask source (a plan copies the rows of its hits).

    The level part (:data:`F_COLUMNS`, ``mz`` to ``edges``) is made for every mosaic at once
    (:func:`level_part`) and kept with the index.  The masks part is filled as plans meet the
    mosaics, from masks already in memory (the source's ``loaded``) or asked for
    (``for_mosaic``), and kept while the source's ``epoch`` stays (a
    :class:`~.cache.MaskStore` drops no masks meanwhile; when it does, every masks part is
    forgotten); a source without an epoch is asked per plan, as the Python loop does.  The
    arrays the rows point to are kept in :attr:`kept`, which a plan holds while it runs.
    """

    def __init__(self, index: MosaicIndex, masks: Any, map_resolution: float,
                 z_choice: ZChoice) -> None:
        self.f, self.i, self.edges = level_part(index, map_resolution, z_choice)
        self.masks = masks
        self.epoch = getattr(masks, "epoch", None)
        self.loaded = getattr(masks, "loaded", None)
        self.kept: list[Any] = []
        self.lock = threading.Lock()

    @staticmethod
    def of(index: MosaicIndex, masks: Any, map_resolution: float,
           z_choice: ZChoice) -> HitTable:
        """The table of ``index`` for these settings and source (made on first use)."""
        key = ("kernel", map_resolution, z_choice)
        t: HitTable | None = index.derived.get(key)
        if t is None or t.masks is not masks:
            t = index.derived[key] = HitTable(index, masks, map_resolution, z_choice)
        return t

    def rows(self, index: MosaicIndex, ids: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, Any, list[Any]]:
        """Copies of the rows of mosaics ``ids`` with the masks parts known by now, the epoch
        they hold for (None: the masks parts are left :data:`UNKNOWN`), and what they
        point to."""
        with self.lock:
            epoch = getattr(self.masks, "epoch", None)
            if epoch is None:
                hi = self.i[ids]
                hi[:, STATE] = UNKNOWN
                return self.f[ids], hi, None, self.kept
            if epoch != self.epoch:  # masks were dropped: forget every masks part
                self.i[:, STATE] = UNKNOWN
                self.kept = []
                self.epoch = epoch
            todo = ids[self.i[ids, STATE] == UNKNOWN]
            if len(todo) and self.loaded is not None:
                ks, parts = [], []
                for k, mz in zip(todo.tolist(), self.i[todo, MZ].tolist(), strict=True):
                    got = self.loaded(index.mosaics[k])
                    if got is not None:
                        values, arrays = masks_part(got, mz)
                        self.kept.append(arrays)
                        ks.append(k)
                        parts.append(values)
                if ks:
                    self.i[ks, STATE:] = parts
            return self.f[ids], self.i[ids], epoch, self.kept

    def put_masks(self, k: int, values: tuple[int, ...], arrays: Any, epoch: Any) -> None:
        """Keep the masks part of row ``k``, given while the source's epoch was ``epoch``."""
        if epoch is not None:
            with self.lock:
                if epoch == self.epoch:
                    self.kept.append(arrays)
                    self.i[k, STATE:] = values


def level_part(index: MosaicIndex, map_resolution: float, z_choice: ZChoice
               ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """The tables of every mosaic of ``index``, level part filled (masks part
    :data:`UNKNOWN`), and the arrays of tile edges they point to.

    Mosaics whose pyramids agree on resolution, levels, tile size and size (the usual case:
    one camera) share ``mz``, ``s``, ``nx`` and ``ny`` (:meth:`~.index.PlacedMosaic.level`);
    their placed corners are the index's boxes (``x0 = px + xmin``, ``y1 = py + ymax``, the
    same sums), and their edges ``round(x0 + mx s, 9)``, ``round(y1 - my s, 9)`` are one
    array per group (:func:`~.index.round9`)."""
    ms = index.mosaics
    n = len(ms)
    f = np.zeros((n, len(F_COLUMNS)), dtype=np.float64)
    i = np.zeros((n, len(I_COLUMNS)), dtype=np.int64)
    groups: dict[tuple[Any, ...], list[int]] | None = index.derived.get("level groups")
    if groups is None:
        groups = {}
        for k, m in enumerate(ms):
            info = m.info
            groups.setdefault((float(info["resolution"]), int(info["max_zoom"]),
                               int(info["tile_size"]), int(info["width"]),
                               int(info["height"])), []).append(k)
        index.derived["level groups"] = groups
    boxes = index.boxes
    keep = []
    for rows in groups.values():
        m = ms[rows[0]]
        mz, s, _, _, nx, ny = m.level(map_resolution, z_choice)
        x0, y1 = boxes[rows, 0], boxes[rows, 3]
        e = np.ascontiguousarray(round9(np.concatenate(
            [x0[:, None] + np.arange(nx + 1, dtype=np.float64) * s,
             y1[:, None] - np.arange(ny, dtype=np.float64) * s], axis=1)))
        keep.append(e)
        f[rows, 0], f[rows, 1], f[rows, 2] = s, x0, y1
        i[rows, MZ], i[rows, NX], i[rows, NY] = mz, nx, ny
        i[rows, EDGES] = e.ctypes.data + 8 * (nx + 1 + ny) * np.arange(len(rows))
    return f, i, keep


def masks_part(got: Any, mz: int) -> tuple[tuple[int, ...], Any]:
    """The masks part of a hit's row at level ``mz`` (``state`` to ``n_sure``) from its
    :class:`~.cache.MosaicMasks`, and the arrays it points to; made once per masks and
    level (:func:`prepare`)."""
    got_part: tuple[tuple[int, ...], Any] | None = got.derived.get(("kernel", mz))
    if got_part is None:
        prepare(got)
        got_part = got.derived.get(("kernel", mz))
        if got_part is None:  # no tile file at that level
            arrays = got.derived["kernel"]
            got_part = ((LOADED, 0, 0, 0, *arrays[1]), arrays[0])
    return got_part


def prepare(got: Any) -> None:
    """Make ahead the rows :func:`masks_part` gives for every level of a mosaic's masks
    (:class:`~.cache.MosaicMasks`): its words, tile rows and their addresses (a warm-up,
    :meth:`~.cache.MaskStore.preload`)."""
    if "kernel" in got.derived:
        return
    may, sure, sure_row = got.words()
    rows, at = got.levels()
    arrays = (rows, may, sure, sure_row)
    tail = (may.ctypes.data, sure.ctypes.data, sure_row.ctypes.data, int(got.cells),
            may.shape[0], sure.shape[0])
    base = rows.ctypes.data
    for z, (off, nx, ny) in at.items():
        got.derived[("kernel", z)] = ((LOADED, base + 4 * off, nx, ny, *tail), arrays)
    got.derived["kernel"] = (arrays, tail)


@functools.lru_cache(maxsize=8)
def _full(size: int) -> np.ndarray:
    """The bitmap of a ``size x size`` map tile with every pixel set (copied per plan)."""
    nw = -(-size // 64)
    row = np.zeros(nw, dtype=np.uint64)
    for w in range(nw):
        row[w] = (1 << min(64, size - 64 * w)) - 1
    out = np.repeat(row[None], size, axis=0)
    out.flags.writeable = False
    return out


def plan_hits(index: MosaicIndex, masks: Any, bounds: Bounds, map_resolution: float,
              z_choice: ZChoice, erosion: int, tile_size: int, hits: Sequence[PlacedMosaic],
              ids: np.ndarray, stats: Any = None) -> list[tuple[int, int, int, int]]:
    """:func:`~.plan.plan_tile` through :func:`cull`, for a source with ``for_mosaic``:
    ``hits`` are ``index.mosaics[ids]``; ``stats`` a :class:`~.plan.PlanStats` or None."""
    table = HitTable.of(index, masks, map_resolution, z_choice)
    hf, hi, epoch, kept = table.rows(index, ids)
    free = _full(tile_size).copy()
    scratch = np.empty((3, *free.shape), dtype=np.uint64)
    out = np.empty((OUT_ROWS, 3), dtype=np.int64)
    state = np.zeros(6, dtype=np.int64)
    bx0, by0, bx1, by1 = (float(v) for v in bounds)
    mres, k = float(map_resolution), int(erosion)
    mine: list[Any] = []  # the masks this plan asked for (``kept``: those of the table)
    start = len(ids) - 1
    while True:
        r = cull(hf, hi, bx0, by0, bx1, by1, mres, k, free, scratch, out, state, start)
        if r == FINISHED:
            break
        if r == NEED_ROOM:
            out = np.empty((int(state[CANDIDATES]), 3), dtype=np.int64)
            continue
        got = masks.for_mosaic(hits[r]) or None
        if got is None:
            hi[r, STATE] = NO_MASKS
        else:
            values, arrays = masks_part(got, int(hi[r, MZ]))
            mine.append(arrays)
            hi[r, STATE:] = values
            table.put_masks(int(ids[r]), values, arrays, epoch)
        start = r
    del kept, mine  # the arrays the rows point to: held until the loop is done
    if epoch is not None and getattr(masks, "full", False):  # as for_mosaic would have
        masks.touch([hits[h] for h in np.flatnonzero(hi[:, STATE] == USED)[::-1].tolist()])
    mz = hi[:, MZ].tolist()
    chosen = [(hits[h].point, mz[h], mx, my) for h, mx, my in out[: state[N_OUT]].tolist()]
    chosen.reverse()
    if stats is not None:
        stats.candidates += int(state[CANDIDATES])
        stats.fed += int(state[FED])
        stats.drawn += len(chosen)
        if state[EARLY]:
            stats.done_early = True
    return chosen


def is_cached() -> bool:
    """Whether numba's cache holds :func:`cull` compiled from this very source (read through
    numba's private cache index, defensively: False when it cannot tell)."""
    try:
        return bool(cast(Any, cull)._cache._cache_file._load_index())
    except Exception:
        return False


def warm_up() -> None:
    """Compile :func:`cull` (or load it from numba's cache) on a tiny plan: one 16 px mosaic
    tile, fully valid, in a 16 px map tile (the types of every real call)."""
    from pathlib import Path

    from .cache import MosaicMasks

    info = {"extent": [0, 0, 16, 16], "resolution": 1.0, "max_zoom": 0, "tile_size": 16,
            "width": 16, "height": 16}
    index = MosaicIndex([PlacedMosaic(0, "warm-up", info, 0, (0.0, 0.0))])
    full = np.packbits(np.ones(256, dtype=bool))[None]

    class Masks:
        def for_mosaic(self, m: PlacedMosaic) -> MosaicMasks:
            return MosaicMasks(Path("warm-up"), 1, 16, {(0, 0, 0): 0}, full,
                               np.zeros((0, 32), np.uint8), [-1], 0)

    got = plan_hits(index, Masks(), (0.0, 0.0, 16.0, 16.0), 1.0, "finer", 3, 16,
                    index.mosaics, np.zeros(1, dtype=np.intp))
    assert got == [(0, 0, 0, 0)], got
