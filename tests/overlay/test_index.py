"""Footprints and the spatial index (rovermap.overlay.index)."""

from __future__ import annotations

import numpy as np
import pytest

from rovermap.overlay.index import (
    MapGrid,
    MosaicIndex,
    PlacedMosaic,
    candidate_tiles,
    choose_level,
    intersects,
    level_tiles,
    mosaic_tile_bounds,
    mosaic_tile_range,
)

INFO = {"extent": [-15.0, -15.0, 15.0, 15.0], "resolution": 0.04, "max_zoom": 2,
        "tile_size": 256, "width": 750, "height": 750, "path": "{z}/{x}/{y}.webp"}


def test_tile_bounds_tile_the_level() -> None:
    nx, ny = level_tiles(INFO, 2)
    assert (nx, ny) == (3, 3)
    b00 = mosaic_tile_bounds(INFO, (5.0, 5.0), 2, 0, 0)
    assert b00[0] == pytest.approx(-10.0) and b00[3] == pytest.approx(20.0)
    b10 = mosaic_tile_bounds(INFO, (5.0, 5.0), 2, 1, 0)
    assert b10[0] == pytest.approx(b00[2])
    b01 = mosaic_tile_bounds(INFO, (5.0, 5.0), 2, 0, 1)
    assert b01[3] == pytest.approx(b00[1])
    assert mosaic_tile_bounds(INFO, (0, 0), 0, 0, 0)[2] == pytest.approx(-15 + 256 * 0.16)


def test_tile_range_equals_brute_force() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        pos = tuple(rng.uniform(-20, 20, 2))
        x0, y0 = rng.uniform(-40, 40, 2)
        b = (x0, y0, x0 + rng.uniform(0.1, 30), y0 + rng.uniform(0.1, 30))
        for mz in range(3):
            nx, ny = level_tiles(INFO, mz)
            want = {(mx, my) for mx in range(nx) for my in range(ny)
                    if intersects(mosaic_tile_bounds(INFO, pos, mz, mx, my), b)}
            mx0, mx1, my0, my1 = mosaic_tile_range(INFO, pos, mz, b)
            got = {(mx, my) for mx in range(mx0, mx1 + 1) for my in range(my0, my1 + 1)}
            assert got == want


def test_strtree_equals_brute_force_and_is_in_draw_order() -> None:
    rng = np.random.default_rng(2)
    ms = [PlacedMosaic(i, f"m{i}", INFO, int(rng.integers(0, 50)), tuple(rng.uniform(0, 200, 2)))
          for i in range(120)]
    idx = MosaicIndex(ms)
    for _ in range(100):
        x0, y0 = rng.uniform(-20, 200, 2)
        b = (x0, y0, x0 + rng.uniform(1, 50), y0 + rng.uniform(1, 50))
        got = idx.query_tree(b)
        assert [m.point for m in got] == [m.point for m in idx.query_brute(b)]
        assert [m.point for m in got] == [m.point for m in idx.query(b)]
        orders = [(m.draw_order, m.point) for m in got]
        assert orders == sorted(orders)


def test_candidate_tiles_bottom_first() -> None:
    ms = [PlacedMosaic(1, "a", INFO, 5, (0.0, 0.0)), PlacedMosaic(2, "b", INFO, 1, (1.0, 0.0))]
    c = list(candidate_tiles(MosaicIndex(ms), (-1.0, -1.0, 1.0, 1.0), 0.04))
    assert [m.point for m, *_ in c] == [2, 1]
    assert all(mz == 2 for _, mz, _, _ in c)


def test_choose_level_finer_and_nearest() -> None:
    assert choose_level(INFO, 0.04) == 2
    assert choose_level(INFO, 0.079) == 2
    assert choose_level(INFO, 0.08) == 1
    assert choose_level(INFO, 0.01) == 2
    assert choose_level(INFO, 100.0) == 0
    assert choose_level(INFO, 0.1, "nearest") == 1
    assert choose_level(INFO, 0.12, "nearest") == 0


def test_map_grid_round_trip() -> None:
    g = MapGrid()
    for z in (10, 13, 15):
        x, y = g.tile_at(z, 123.4, -56.7)
        b = g.tile_bounds(z, x, y)
        assert b[0] <= 123.4 < b[2] and b[1] < -56.7 <= b[3]
        assert g.tile_range(z, b) == (x, x, y, y)
    assert MapGrid.from_dict(g.to_dict()) == g
