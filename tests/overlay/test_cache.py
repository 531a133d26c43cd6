"""Masks and the plan cache (rovermap.overlay.cache)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from rovermap.errors import InputError, InputNotFoundError
from rovermap.overlay.cache import (
    MaskStore,
    MosaicMasks,
    OverlayCache,
    build_masks,
    downsample_masks,
)
from rovermap.overlay.index import MapGrid, intersects

from .conftest import TS, rgba, write_pyramid


def _pyramid(tmp_path: Path) -> tuple[Path, dict[tuple[int, int, int], np.ndarray]]:
    rng = np.random.default_rng(3)
    masks = {(1, x, y): rng.random((TS, TS)) < 0.7 for x in range(2) for y in range(2)}
    masks[(1, 1, 1)][:] = False                       # a tile file without data
    masks[(0, 0, 0)] = rng.random((TS, TS)) < 0.5
    d = tmp_path / "m"
    write_pyramid(d, {k: rgba(m) for k, m in masks.items()}, width=2 * TS, height=2 * TS,
                  max_zoom=1, resolution=0.5)
    return d, masks


def test_build_masks_round_trip(tmp_path: Path) -> None:
    d, masks = _pyramid(tmp_path)
    path = build_masks(d)
    assert path == d / "masks.npz" and not list(d.glob(".*tmp*"))
    mm = MosaicMasks.load(path)
    for k, m in masks.items():
        assert mm.exists(*k) and mm.has_data(*k) == bool(m.any())
        t = mm.tile(*k)
        if not m.any():
            assert t is None
        else:
            assert t is not None and np.array_equal(t[0], m) and np.array_equal(t[1], m)
    assert not mm.exists(1, 5, 5) and mm.tile(1, 5, 5) is None


def test_coarse_masks_bound_the_data(tmp_path: Path) -> None:
    d, masks = _pyramid(tmp_path)
    mm = MosaicMasks.load(build_masks(d, factor=4))
    for k, m in masks.items():
        t = mm.tile(*k)
        if t is None:
            continue
        may = np.kron(t[0], np.ones((4, 4), bool))
        sure = np.kron(t[1], np.ones((4, 4), bool))
        assert (m <= may).all() and (sure <= m).all()
    a, s = downsample_masks(np.ones((8, 8), bool), 4)
    assert a.all() and s.all() and a.shape == (2, 2)


def test_build_masks_bad_input(tmp_path: Path) -> None:
    with pytest.raises(InputNotFoundError, match="pyramid"):
        build_masks(tmp_path)
    d, _ = _pyramid(tmp_path)
    with pytest.raises(InputError, match="divide"):
        build_masks(d, factor=3)
    (d / "0" / "0" / "0.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match=r"0\.png"):
        build_masks(d)


def test_mask_store_lazy_lru_and_rebuild(tmp_path: Path) -> None:
    d, _ = _pyramid(tmp_path)
    store = MaskStore(capacity=1)
    assert store.masks(d).tile(0, 0, 0) is not None and store.builds == 1
    store.masks(d)
    assert store.loads == 1                                   # from the LRU
    d2, _ = _pyramid(tmp_path / "other")
    store.masks(d2)
    store.masks(d)
    assert store.loads == 3 and store.builds == 2             # evicted, reloaded, not rebuilt
    # the pyramid is rebuilt: its masks are stale and rebuilt on next load
    write_pyramid(d, {(0, 0, 0): rgba(np.ones((TS, TS), bool))}, width=TS, height=TS,
                  max_zoom=0, resolution=1.0)
    st = (d / "masks.npz").stat()
    os.utime(d / "masks.npz", ns=(st.st_atime_ns, st.st_mtime_ns - 10**9))
    store.forget(d)
    t = store.masks(d).tile(0, 0, 0)
    assert t is not None and t[0].all() and store.builds == 3


def test_cache_hit_on_repeat() -> None:
    c = OverlayCache(MapGrid())
    assert c.get((13, 5, 5), ("sig",)) is None
    c.put((13, 5, 5), ("sig",), [(1, 2, 0, 0)])
    for _ in range(3):
        assert c.get((13, 5, 5), ("sig",)) == [(1, 2, 0, 0)]
    assert (c.hits, c.misses) == (3, 1) and c.hit_rate == 0.75


def test_invalidation_touches_only_affected_map_tiles() -> None:
    g = MapGrid()
    c = OverlayCache(g)
    cx, cy = g.tile_at(13, 0.0, 0.0)
    keys = [(z, x, y) for z in (12, 13) for x in range(cx - 8, cx + 8)
            for y in range(cy - 8, cy + 8)]
    for k in keys:
        c.put(k, (), [])
    old = (-1.0, -1.0, 29.0, 29.0)            # a 30 m mosaic dragged by 5 m east
    new = (4.0, -1.0, 34.0, 29.0)
    n = c.invalidate_mosaic(7, old, new)
    gone = {k for k in keys if k not in c}
    want = {k for k in keys
            if intersects(g.tile_bounds(*k), old) or intersects(g.tile_bounds(*k), new)}
    assert gone == want and n == len(want) and 0 < n < len(keys)
    assert c.invalidate_mosaic(8, None, (1000.0, 1000.0, 1001.0, 1001.0)) == 0


def test_mask_store_loads_each_mosaic_once_from_many_threads(tmp_path: Path) -> None:
    """Threads asking for the same mosaics at once: each file is built and loaded once, and
    every thread gets the same masks."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    dirs = [_pyramid(tmp_path / f"m{i}")[0] for i in range(4)]
    store = MaskStore()
    start = threading.Barrier(8, timeout=30)

    def ask(k: int) -> list[MosaicMasks]:
        start.wait()
        return [store.masks(dirs[(k + i) % 4]) for i in range(4)]

    with ThreadPoolExecutor(8) as ex:
        got = list(ex.map(ask, range(8)))
    assert store.loads == 4 and store.builds == 4
    by_dir = {d: {id(store.masks(d))} for d in dirs}
    for k, row in enumerate(got):
        for i, m in enumerate(row):
            assert id(m) in by_dir[dirs[(k + i) % 4]]


def test_preload_loads_fresh_files_and_builds_none(tmp_path: Path) -> None:
    built, _ = _pyramid(tmp_path / "built")
    build_masks(built)
    unbuilt, _ = _pyramid(tmp_path / "unbuilt")              # no masks.npz yet
    gone = tmp_path / "gone"                                  # no pyramid at all
    store = MaskStore()
    assert store.preload([built, unbuilt, gone]) == 1
    assert store.loads == 1 and store.builds == 0
    assert store.preload([built]) == 0                        # already in memory
    assert store.masks(unbuilt) is not None and store.builds == 1   # left to the plans


def test_unreadable_masks_file_is_rebuilt(tmp_path: Path) -> None:
    d, masks = _pyramid(tmp_path)
    (d / "masks.npz").write_bytes(b"PK\x05\x06 not a zip file")
    store = MaskStore()
    t = store.masks(d).tile(0, 0, 0)
    assert t is not None and np.array_equal(t[0], masks[(0, 0, 0)]) and store.builds == 1
