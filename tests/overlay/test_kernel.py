"""The compiled plan loop (overlay/kernel.py) gives the Python loop's plans, bit for bit.

``plan_tile(kernel=False)`` (the Python loop, itself checked against the scipy reference in
test_exact.py) and ``plan_tile(kernel=True)`` must agree on every plan and counter: random
mosaics at random placements, mask sizes that are and are not multiples of 64 cells, map
tiles of 1 to 4 words a row, one map pixel per cell, per 2 or 4 cells (coarser than the
coarsest level), 2, 4 or 8 pixels per cell (finer than the finest) and odd scales (read cell
by cell), erosion 1 to 4, empty and partial masks, missing tiles, mosaics without masks,
map-tile edges and plans that finish early; through a source asked per plan and one whose
masks the kernel keeps (a ``MaskStore`` and its epoch, LRU and files included).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rovermap.overlay import kernel
from rovermap.overlay.cache import MaskStore, MosaicMasks, build_masks
from rovermap.overlay.cull import sample_indices
from rovermap.overlay.index import MapGrid, MosaicIndex, PlacedMosaic, round9
from rovermap.overlay.plan import PlanStats, plan_tile, warm_kernel

from .conftest import blob_tiles, masks_of, rgba, write_pyramid

Masks = dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]]


@pytest.fixture(scope="module", autouse=True)
def _compiled() -> None:
    assert warm_kernel(force=True)


class Memory:
    """Packed masks in memory, asked for per plan (``for_mosaic``, no epoch); with
    ``kept=True`` also ``epoch``, ``loaded``, ``full`` and ``touch``, as a
    :class:`MaskStore` has them (the kernel then keeps the masks in its tables)."""

    def __init__(self, masks: dict[int, Masks], n: int, kept: bool = False,
                 none: frozenset[int] = frozenset()) -> None:
        self.masks, self.n, self.none = masks, n, none
        self.made: dict[int, MosaicMasks] = {}
        self.asked: list[int] = []
        self.touched: list[int] = []
        if kept:
            self.epoch = 0
            self.full = True
            self.loaded = lambda m: self.made.get(m.point)
            self.touch = lambda ms: self.touched.extend(m.point for m in ms)

    def tile(self, m: PlacedMosaic, z: int, x: int, y: int
             ) -> tuple[np.ndarray, np.ndarray] | None:
        return None if m.point in self.none else self.masks[m.point].get((z, x, y))

    def for_mosaic(self, m: PlacedMosaic) -> MosaicMasks | None:
        self.asked.append(m.point)
        if m.point in self.none:
            return None
        if m.point not in self.made:
            self.made[m.point] = masks_of(self.masks[m.point], self.n)
        return self.made[m.point]


def scene(seed: int, n: int, full: bool = False) -> tuple[MosaicIndex, dict[int, Masks]]:
    """Random mosaics of 3 levels of ``n``-cell tiles (0.5 m at the finest) at random,
    grid-aligned or half-pixel positions: blobs with holes and semi-transparent rims, empty
    and missing tiles (``full``: valid everywhere, so plans finish early)."""
    rng = np.random.default_rng(seed)
    mosaics, masks = [], {}
    for p in range(int(rng.integers(1, 16))):
        w, h = (int(v) for v in rng.integers(n // 2, 3 * n + 1, 2))
        res = 0.5
        info = {"tile_size": n, "width": w, "height": h, "max_zoom": 2, "resolution": res,
                "extent": [-w * res / 2, -h * res / 2, w * res / 2, h * res / 2],
                "path": "{z}/{x}/{y}.png"}
        kind = rng.integers(3)
        pos = rng.uniform(-n * 0.3, n * 0.3, 2)
        if kind == 1:
            pos = np.round(pos / res) * res + np.array([w % 2, h % 2]) * res / 2
        elif kind == 2:
            pos = np.round(pos / res) * res + res / 4 + rng.choice([-1e-12, 0, 1e-12], 2)
        yy, xx = np.mgrid[0:h, 0:w]
        blob = (((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
                < rng.uniform(0.5, 1.3))
        blob &= rng.random((h, w)) > rng.uniform(0, 0.15)
        if full:
            blob[:] = True
        masks[p] = blob_tiles(blob, info, n, rng, keep_empty=True, rims=not full)
        mosaics.append(PlacedMosaic(p, f"m{p}", info, int(rng.integers(0, 50)),
                                    (float(pos[0]), float(pos[1]))))
    return MosaicIndex(mosaics), masks


def both(index: MosaicIndex, src: Any, b: tuple[float, float, float, float], res: float,
         erosion: int, size: int) -> tuple[list[Any], PlanStats]:
    """The plan and counters through the Python loop and the kernel; asserts they agree."""
    want_st, got_st = PlanStats(), PlanStats()
    want = plan_tile(index, src, b, res, erosion=erosion, tile_size=size, stats=want_st,
                     kernel=False)
    got = plan_tile(index, src, b, res, erosion=erosion, tile_size=size, stats=got_st,
                    kernel=True)
    assert got == want and got_st == want_st, (b, res, erosion, size, got_st, want_st)
    return got, got_st


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([16, 64, 24]),
       st.sampled_from([16, 40, 64, 100, 256]), st.sampled_from([1.0, 0.75, 0.6]),
       st.booleans(), st.booleans())
def test_kernel_plans_equal_the_python_plans(seed: int, n: int, size: int, scale: float,
                                             kept: bool, full: bool) -> None:
    index, masks = scene(seed, n, full)
    rng = np.random.default_rng(seed + 1)
    src = Memory(masks, n, kept=kept, none=frozenset({0}) if seed % 5 == 0 else frozenset())
    # res0: a map pixel of 0.5 m at z = 14 (scale 1), so z = 11..17 go from 4 pixels per
    # cell... 8 cells per pixel (coarser than the coarsest level); scale != 1: odd ratios
    grid = MapGrid(origin=(-40.0, 40.0), res0=scale * 0.5 * 2.0**14 * n / size,
                   tile_size=size)
    for z in range(10, 18):
        for _ in range(2):
            x, y = grid.tile_at(z, *rng.uniform(-n * 0.4, n * 0.4, 2))
            for erosion in (1, 2, 3, 4):
                both(index, src, grid.tile_bounds(z, x, y), grid.resolution(z), erosion, size)


def test_plans_on_mask_store_files_and_its_lru(tmp_path: Path) -> None:
    """Real masks files through a MaskStore: preloaded (the kernel's rows made ahead), loaded
    by the plans themselves, with a store too small to hold them (epoch changes), and coarse
    masks (4 x 4 pixels a cell: may and sure bounds)."""
    index, masks = scene(11, 16)
    index2, masks2 = scene(12, 64)
    placed = []
    for k, (ix, ms, n) in enumerate(((index, masks, 16), (index2, masks2, 64))):
        for m in ix.mosaics:
            d = tmp_path / f"m{k}-{m.point}"
            tiles = {t: np.where(s[..., None], rgba(a), rgba(a) // 2)
                     for t, (a, s) in ms[m.point].items()}
            info = write_pyramid(d, tiles, width=int(m.info["width"]),
                                 height=int(m.info["height"]), max_zoom=2,
                                 resolution=0.5 * 16 / n, extent=list(m.info["extent"]))
            info["tile_size"] = n
            (d / "pyramid.json").write_text(json.dumps(info))
            build_masks(d)
            placed.append(PlacedMosaic(100 * k + m.point, m.layer_id, info, m.draw_order,
                                       m.position, d))
    both_index = MosaicIndex(placed)
    grid = MapGrid(origin=(-40.0, 40.0), res0=0.5 * 2.0**14, tile_size=32)
    for store in (MaskStore(), MaskStore(capacity=3), MaskStore(factor=4)):
        if store.capacity > 3:
            store.preload([m.pyramid_dir for m in placed if m.pyramid_dir], kernel.prepare)
        for z in (11, 12, 13, 14, 15, 16):
            x0, x1, y0, y1 = grid.tile_range(z, (-8, -8, 8, 8))
            for x in range(x0, x1 + 1):
                for y in range(y0, y1 + 1):
                    b = grid.tile_bounds(z, x, y)
                    both(both_index, store, b, grid.resolution(z), 3, 32)
        assert store.epoch > 0 if store.capacity == 3 else store.epoch == 0


def test_masks_are_asked_for_where_the_python_loop_asks() -> None:
    """A source asked per plan is asked for the same mosaics, in the same order (the first
    uncovered tile of each), and a kept one is marked used for the same ones."""
    index, masks = scene(4, 16, full=True)
    grid = MapGrid(origin=(-40.0, 40.0), res0=0.5 * 2.0**14 * 16 / 32, tile_size=32)
    early = 0
    for z in (12, 13, 14):
        b = grid.tile_bounds(z, *grid.tile_at(z, 0.0, 0.0))
        a, c = Memory(masks, 16), Memory(masks, 16)
        plan_tile(index, a, b, grid.resolution(z), tile_size=32, kernel=False)
        _, stats = both(index, c, b, grid.resolution(z), 3, 32)
        early += stats.done_early
        assert a.asked == c.asked[: len(c.asked) // 2]
        kept = Memory(masks, 16, kept=True)
        plan_tile(index, kept, b, grid.resolution(z), tile_size=32, kernel=True)
        kept.asked.clear()
        plan_tile(index, kept, b, grid.resolution(z), tile_size=32, kernel=True)
        assert kept.asked == [] and kept.touched[-len(a.asked):] == a.asked
    assert early  # some plans finish before the last candidate


@settings(max_examples=300, deadline=None)
@given(st.sampled_from([16, 24, 64, 256]), st.integers(-300, 300),
       st.sampled_from([0.0, 0.25, 0.5, 0.75, 0.3]), st.integers(-2, 2),
       st.sampled_from([1, 2, 4, 0.5, 0.25, 0.125, 0.75, 1.5]), st.integers(-2, 2),
       st.sampled_from([16, 40, 64, 256]), st.integers(0, 2**31 - 1))
def test_sampled_rows_equal_sample_indices(n: int, whole: int, frac: float, ulps: int,
                                           scale: float, sulps: int, length: int,
                                           seed: int) -> None:
    """One map row read from a random mask row: the cells of ``sample_indices`` gathered."""
    offset = float(whole) / 4 + frac
    for _ in range(abs(ulps)):
        offset = math.nextafter(offset, math.copysign(math.inf, ulps))
    size = n / scale
    for _ in range(abs(sulps)):
        size = math.nextafter(size, math.copysign(math.inf, sulps))
    j0, u = sample_indices(n, offset, size, length)
    if u.size == 0:
        return
    j1 = j0 + u.size
    cols = np.empty(length, np.int64)
    pattern = kernel._cells(n, offset, size, j0, j1, cols)
    assert cols[: u.size].tolist() == u.tolist()
    rng = np.random.default_rng(seed)
    cells = rng.random(n) < 0.5
    src = np.zeros((1, -(-n // 64) * 64), np.uint8)
    src[0, :n] = cells
    words = np.packbits(src, axis=1, bitorder="little").view("<u8").astype(np.uint64)
    nw = -(-length // 64)
    free = np.full((1, nw), ~np.uint64(0))
    mask = np.array([kernel._word(w, j0, j1) for w in range(nw)], np.uint64)
    out = np.zeros((1, nw), np.uint64)
    kernel._sample(words, np.zeros(1, np.int64), cols, pattern, 0, 1, j0, j1, free, mask,
              np.empty(nw, np.int64), out)
    got = np.unpackbits(out.view(np.uint8), bitorder="little")[:length].astype(bool)
    want = np.zeros(length, bool)
    want[j0:j1] = cells[u]
    assert got.tolist() == want.tolist(), pattern


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-5e4, 5e4, allow_nan=False), min_size=1, max_size=50),
       st.integers(-3, 3))
def test_round9_is_pythons_round(xs: list[float], shift: int) -> None:
    # also values on and next to the ties of the 9th decimal
    ties = [(math.floor(x * 1e9) + 0.5) / 1e9 for x in xs]
    a = np.array(xs + ties + [math.nextafter(t, math.inf * shift) for t in ties])
    want = np.array([round(v, 9) for v in a.tolist()])
    assert round9(a).view(np.int64).tolist() == want.view(np.int64).tolist()


def test_more_candidates_than_room_and_no_mosaics(monkeypatch: pytest.MonkeyPatch) -> None:
    index, masks = scene(9, 16)
    grid = MapGrid(origin=(-40.0, 40.0), res0=0.5 * 2.0**14, tile_size=64)
    b = grid.tile_bounds(12, *grid.tile_at(12, 0.0, 0.0))
    want = both(index, Memory(masks, 16), b, grid.resolution(12), 3, 64)
    assert want[1].candidates > 1
    monkeypatch.setattr(kernel, "OUT_ROWS", 1)  # the loop asks for room, then runs
    assert both(index, Memory(masks, 16), b, grid.resolution(12), 3, 64) == want
    empty = MosaicIndex([])
    assert both(empty, Memory({}, 16), b, grid.resolution(12), 3, 64)[0] == []


@pytest.mark.slow
def test_a_first_compilation_runs_in_a_process_of_its_own(tmp_path: Path) -> None:
    """With an empty numba cache, a server's warm-up compiles the kernel in a child process
    (a compilation holds the interpreter lock for seconds) and then loads it from the cache
    that child left: no compilation in the server's own process."""
    import os
    import subprocess
    import sys

    code = (
        "from rovermap.overlay import kernel\n"
        "from rovermap.overlay.plan import warm_kernel_soon\n"
        "assert not kernel.is_cached()\n"
        "assert warm_kernel_soon().wait(600)\n"
        "assert kernel.is_cached()\n"
        "st = kernel.cull.stats\n"
        "assert sum(st.cache_hits.values()) == 1 and not st.cache_misses, st\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    env.pop("ROVERMAP_OVERLAY_KERNEL", None)
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stderr
    assert any((tmp_path / "numba").rglob("*.nbi"))
