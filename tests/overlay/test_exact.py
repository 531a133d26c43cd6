"""The optimised plans equal a straightforward reference implementation (paper, III.C).

The reference culls every candidate on whole map-tile arrays: the tile's mask sampled into
the map tile (``window``), ``N = M & ~C``, drawn iff ``scipy.ndimage.binary_erosion(N, k x k,
border_value=1)`` is non-empty (pixels past the map tile's edges count as set), ``C |= S``;
masks read with ``np.load`` and unpacked whole.  ``plan_tile`` must give the very same plans
through both its paths (packed masks of a ``MaskStore``-like source, unpacked masks of any
other source) on generated mosaics at every scale, erosion and alignment, awkward float
offsets included.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from rovermap.overlay.cache import MaskStore, MosaicMasks, build_masks, read_npz
from rovermap.overlay.cull import (
    CoverageCuller,
    Placement,
    from_bits,
    grid_bits,
    has_block,
    has_block_bits,
    placement_for,
    sample_indices,
    to_bits,
    unit_cells,
    window,
)
from rovermap.overlay.index import (
    Bounds,
    MapGrid,
    MosaicIndex,
    PlacedMosaic,
    candidate_tiles,
)
from rovermap.overlay.plan import plan_tile

from .conftest import blob_tiles, masks_of, rgba, write_pyramid

N = 16  # tile size of the generated mosaics (a multiple of 8: packed rows are whole bytes)
Masks = dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]]


def reference_plan(index: MosaicIndex, tile: Any, b: Bounds, res: float, erosion: int,
                   size: int) -> list[tuple[int, int, int, int]]:
    """Section III.C's culling, top-most first, on whole map-tile arrays."""
    cov = np.zeros((size, size), bool)
    out = []
    for m, mz, mx, my in reversed(list(candidate_tiles(index, b, res))):
        if cov.all():
            break
        t = tile(m, mz, mx, my)
        if t is None:
            continue
        w = window(placement_for(m.tile_bounds(mz, mx, my), b, res), t[0].shape[0],
                   (size, size))
        if w.empty:
            continue
        may = np.zeros((size, size), bool)
        sure = np.zeros((size, size), bool)
        may[w.slices] = t[0][w.rows][:, w.cols]
        sure[w.slices] = t[1][w.rows][:, w.cols]
        new = may & ~cov
        if erosion > 1:
            new = ndimage.binary_erosion(new, np.ones((erosion, erosion), bool), border_value=1)
        if new.any():
            out.append((m.point, mz, mx, my))
            cov |= sure
    return out[::-1]


class MemoryMasks:
    """Masks held in memory: ``tile`` (unpacked, any mask source) and ``for_mosaic`` (packed
    :class:`MosaicMasks`, as :class:`MaskStore` gives them)."""

    def __init__(self, masks: dict[int, Masks], packed: bool, prepared: bool = False) -> None:
        self.masks = masks
        self.prepared = prepared
        self.kept: dict[int, MosaicMasks] = {}
        if packed:
            self.for_mosaic = self._for_mosaic

    def tile(self, m: PlacedMosaic, z: int, x: int, y: int
             ) -> tuple[np.ndarray, np.ndarray] | None:
        return self.masks[m.point].get((z, x, y))

    def _for_mosaic(self, m: PlacedMosaic) -> MosaicMasks:
        if m.point not in self.kept:  # kept, as a MaskStore does: bitsets made once each
            self.kept[m.point] = self._make(m)
            if self.prepared:
                self.kept[m.point].prepare_bits()
        return self.kept[m.point]

    def _make(self, m: PlacedMosaic) -> MosaicMasks:
        made: MosaicMasks = masks_of(self.masks[m.point], N)
        return made


def scene(seed: int) -> tuple[MosaicIndex, dict[int, Masks]]:
    """Random mosaics (3 levels of N-pixel tiles) at random, grid-aligned or half-pixel
    positions, with blobs, holes, semi-transparent rims and empty tiles."""
    rng = np.random.default_rng(seed)
    mosaics, masks = [], {}
    for p in range(int(rng.integers(2, 25))):
        w, h = (int(v) for v in rng.integers(N, 4 * N + 1, 2))
        res = 0.5
        info = {"tile_size": N, "width": w, "height": h, "max_zoom": 2, "resolution": res,
                "extent": [-w * res / 2, -h * res / 2, w * res / 2, h * res / 2],
                "path": "{z}/{x}/{y}.png"}
        kind = rng.integers(4)
        pos = rng.uniform(-12, 12, 2)
        if kind == 1:      # on the map grid's pixels at the finest level
            pos = np.round(pos / res) * res + np.array([w % 2, h % 2]) * res / 2
        elif kind == 2:    # half a map pixel off, up to float noise
            pos = np.round(pos / res) * res + res / 4 + rng.choice([-1e-12, 0, 1e-12], 2)
        yy, xx = np.mgrid[0:h, 0:w]
        blob = (((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
                < rng.uniform(0.5, 1.3))
        blob &= rng.random((h, w)) > rng.uniform(0, 0.15)
        masks[p] = blob_tiles(blob, info, N, rng, keep_empty=False)
        order = int(rng.integers(0, 50))
        mosaics.append(PlacedMosaic(p, f"m{p}", info, order, (float(pos[0]), float(pos[1]))))
    return MosaicIndex(mosaics), masks


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_plans_equal_the_reference(seed: int) -> None:
    index, masks = scene(seed)
    rng = np.random.default_rng(seed + 1)
    ref_src = MemoryMasks(masks, packed=False)
    # map pixels of 1/8 .. 4 times the finest mosaic pixel (0.5 m), and an odd scale; map
    # tiles as wide as the masks (their bitsets are the packed rows, prepared or not) and
    # twice as wide; one culler per source kept over the map tiles (bitsets made once)
    for size in (N, N * 2):
        sources = [MemoryMasks(masks, packed, prepared) for packed, prepared in
                   ((True, False), (True, True), (False, False))]
        for res0 in (0.5 * 2.0**14, 0.75 * 2.0**14):
            grid = MapGrid(origin=(-40.0, 40.0), res0=res0 * 2 * N / size, tile_size=size)
            for z in range(11, 17):
                res = grid.resolution(z)
                for _ in range(2):
                    x, y = grid.tile_at(z, *rng.uniform(-12, 12, 2))
                    b = grid.tile_bounds(z, x, y)
                    for erosion in (1, 2, 3, 4):
                        want = reference_plan(index, ref_src.tile, b, res, erosion, size)
                        for k, src in enumerate(sources):
                            got = plan_tile(index, src, b, res, erosion=erosion,
                                            tile_size=size)
                            assert got == want, (size, z, x, y, erosion, k)


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 300), st.integers(-400, 400), st.sampled_from([0.5, 0.25, 0.75, 0.0]),
       st.integers(-3, 3), st.sampled_from([1, 2]), st.integers(-4, 4), st.integers(1, 300))
def test_unit_cells_equal_sample_indices(n: int, whole: int, frac: float, ulps: int,
                                         scale: int, sulps: int, length: int) -> None:
    offset = float(whole) + frac
    for _ in range(abs(ulps)):
        offset = math.nextafter(offset, math.copysign(math.inf, ulps))
    size = n / scale
    for _ in range(abs(sulps)):
        size = math.nextafter(size, math.copysign(math.inf, sulps))
    got = unit_cells(n, offset, size, length)
    j0, u = sample_indices(n, offset, size, length)
    if got is None:
        return
    assert got[0] == j0 and got[1] - got[0] == u.size
    assert np.arange(n)[got[2]].tolist() == u.tolist()


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 12), st.integers(1, 12), st.integers(1, 5), st.integers(0, 2**31 - 1))
def test_has_block_bits_is_erosion_with_border_set(h: int, w: int, k: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.random((h, w)) < rng.uniform(0.3, 1.0)
    want = bool(ndimage.binary_erosion(a, np.ones((k, k), bool), border_value=1).any()) \
        if k > 1 else bool(a.any())
    assert has_block_bits(to_bits(a, 0, 0, w), k, grid_bits(h, w)) == want
    assert has_block(a, k) == want
    assert from_bits(to_bits(a, 0, 0, w), h, w).tolist() == a.tolist()
    # placed at an offset in a larger map tile: the bits of the window
    r0, c0 = int(rng.integers(0, 4)), int(rng.integers(0, 4))
    big = np.zeros((h + 4, w + 4), bool)
    big[r0: r0 + h, c0: c0 + w] = a
    assert from_bits(to_bits(a, r0, c0, w + 4), h + 4, w + 4).tolist() == big.tolist()
    g = grid_bits(h + 4, w + 4)
    assert from_bits(g.rect(r0, r0 + h, c0, c0 + w), h + 4, w + 4)[big].all()


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([1, 2]), st.integers(0, 1), st.integers(0, 1),
       st.sampled_from([N // 2, N, N * 2]))
def test_mask_bits_are_the_sampled_masks(seed: int, step: int, pr: int, pc: int,
                                         width: int) -> None:
    index, masks = scene(seed)
    src = MemoryMasks(masks, packed=True)
    for m in index.mosaics[:3]:
        mm = src.for_mosaic(m)
        for i in range(min(4, len(mm.sure_row))):
            for sure in (False, True):
                a = mm.unpacked(i)[int(sure)][pr % step::step, pc % step::step]
                got = mm.bits(i, sure, step, pr % step, pc % step, width)
                if a.shape[1] > width:
                    assert got is None
                else:
                    assert got is not None
                    assert from_bits(got, a.shape[0], width)[:, : a.shape[1]].tolist() \
                        == a.tolist()
                    assert got >> (width * a.shape[0]) == 0
        kept = dict(mm._bits)
        mm._bits.clear()
        mm.prepare_bits()
        for key, v in kept.items():
            if key[2] == 1 and key[5] == mm.cells:
                assert mm._bits[key] == v


def test_hidden_only_when_nothing_can_show() -> None:
    c = CoverageCuller((8, 8), erosion=1)
    assert c.hidden(Placement(9.0, 0.0, 4.0))               # outside the map tile
    assert not c.hidden(Placement(0.0, 0.0, 4.0))
    c.feed(np.ones((4, 4), bool), Placement(0.0, 0.0, 4.0))
    assert c.hidden(Placement(0.0, 0.0, 4.0)) and c.hidden(Placement(1.0, 1.0, 2.0))
    assert not c.hidden(Placement(0.0, 0.0, 5.0))


def test_read_npz_equals_np_load(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    d = tmp_path / "m"
    write_pyramid(d, {(0, 0, 0): rgba(rng.random((16, 16)) < 0.6)}, width=16, height=16,
                  max_zoom=0, resolution=1.0)
    arrays: dict[str, Any] = {
        "a": rng.random((3, 4)), "b": np.arange(7, dtype=np.int32), "s": np.array("txt"),
        "e": np.zeros((0, 3), np.uint8), "f": np.asfortranarray(np.eye(3)),
        "c": np.int32(4), "t": np.array([True, False])}
    np.savez_compressed(tmp_path / "c.npz", **arrays)
    np.savez(tmp_path / "u.npz", **arrays)                  # stored, not deflated
    for p in (build_masks(d), tmp_path / "c.npz", tmp_path / "u.npz"):
        got = read_npz(p)
        with np.load(p) as f:
            assert sorted(got) == sorted(f.files)
            for k in f.files:
                assert got[k].dtype == f[k].dtype and np.array_equal(got[k], f[k]), (p, k)


def test_mask_store_plans_equal_the_reference_on_files(tmp_path: Path) -> None:
    index, masks = scene(11)
    placed = []
    for m in index.mosaics:
        d = tmp_path / f"m{m.point}"
        tiles = {k: np.where(s[..., None], rgba(a), rgba(a) // 2) for k, (a, s) in
                 masks[m.point].items()}
        write_pyramid(d, tiles, width=int(m.info["width"]), height=int(m.info["height"]),
                      max_zoom=2, resolution=0.5, extent=list(m.info["extent"]))
        build_masks(d)
        placed.append(PlacedMosaic(m.point, m.layer_id, m.info, m.draw_order, m.position, d))
    index = MosaicIndex(placed)
    store = MaskStore()

    def from_file(m: PlacedMosaic, z: int, x: int, y: int
                  ) -> tuple[np.ndarray, np.ndarray] | None:
        assert m.pyramid_dir is not None
        with np.load(m.pyramid_dir / "masks.npz") as f:
            hit = np.flatnonzero((f["tiles"] == (z, x, y)).all(axis=1))
            if hit.size == 0 or not f["nonempty"][hit[0]]:
                return None
            i = int(f["nonempty"][: hit[0]].sum())
            may = np.unpackbits(f["may"][i], count=N * N).reshape(N, N).astype(bool)
            j = int(f["sure_row"][i])
            sure = may if j < 0 else np.unpackbits(f["sure"][j], count=N * N).reshape(
                N, N).astype(bool)
            return may, sure

    grid = MapGrid(origin=(-40.0, 40.0), res0=0.5 * 2.0**14, tile_size=N * 2)
    for z in (12, 13, 14, 15):
        for x in range(*grid.tile_range(z, (-20, -20, 20, 20))[:2]):
            for y in range(*grid.tile_range(z, (-20, -20, 20, 20))[2:]):
                b = grid.tile_bounds(z, x, y)
                want = reference_plan(index, from_file, b, grid.resolution(z), 3, N * 2)
                assert plan_tile(index, store, b, grid.resolution(z), tile_size=N * 2) == want
