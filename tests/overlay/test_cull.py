"""Coverage culling (rovermap.overlay.cull)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from rovermap.overlay.cull import (
    CoverageCuller,
    Placement,
    adds_coverage,
    binarize,
    composite,
    has_block,
    placement_for,
    window,
)

FULL = Placement(0.0, 0.0, 32.0)


def test_binarize_alpha_and_opaque() -> None:
    t = np.zeros((4, 4, 4), np.uint8)
    t[1:3, 1:3, 3] = 1
    assert binarize(t).sum() == 4
    assert binarize(np.zeros((4, 4, 3), np.uint8)).all()


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5, 7])
def test_has_block_is_erosion_with_border_set(k: int) -> None:
    rng = np.random.default_rng(k)
    for _ in range(30):
        a = rng.random((12, 9)) < rng.uniform(0.3, 0.95)
        want = bool(ndimage.binary_erosion(a, np.ones((k, k), bool), border_value=1).any())
        assert has_block(a, k) == want


def test_fully_hidden_tile_is_skipped_and_done() -> None:
    c = CoverageCuller((32, 32), erosion=3)
    assert c.feed(np.ones((32, 32), bool), FULL)
    assert c.is_done
    assert not c.feed(np.ones((32, 32), bool), FULL)


def test_hidden_behind_partial_top_is_skipped() -> None:
    top = np.zeros((32, 32), bool)
    top[:, :20] = True
    below = np.zeros((32, 32), bool)
    below[4:28, 2:18] = True            # entirely inside the top tile's data
    c = CoverageCuller((32, 32))
    assert c.feed(top, FULL)
    assert not c.is_done
    assert not c.feed(below, FULL)


def test_tile_adding_large_area_is_drawn() -> None:
    top = np.zeros((32, 32), bool)
    top[:, :16] = True
    c = CoverageCuller((32, 32))
    assert c.feed(top, FULL)
    assert c.feed(np.ones((32, 32), bool), FULL)
    assert c.is_done


def test_specks_are_dropped_unless_no_erosion() -> None:
    top = np.ones((32, 32), bool)
    top[5, 5] = top[10, 20] = top[20, 7] = False                     # scattered 1-px holes
    top[15:17, 15:17] = False                                         # a 2 x 2 hole
    for k, drawn in ((3, False), (2, True), (1, True)):
        c = CoverageCuller((32, 32), erosion=k)
        c.feed(top, FULL)
        assert c.feed(np.ones((32, 32), bool), FULL) is drawn
    assert not adds_coverage(np.ones((32, 32), bool), top, 3)


def test_thin_strip_at_map_tile_edge_counts() -> None:
    # A 2-px strip along the map tile's edge may continue next door: not a speck.
    top = np.ones((32, 32), bool)
    top[:, 30:] = False
    c = CoverageCuller((32, 32), erosion=3)
    c.feed(top, FULL)
    assert c.feed(np.ones((32, 32), bool), FULL)


def test_offset_and_scale_placement() -> None:
    # An 8 x 8 mask drawn at 2x over the right half of a 16 x 16 map tile.
    c = CoverageCuller((16, 16), erosion=1)
    m = np.ones((8, 8), bool)
    assert c.feed(m, Placement(8.0, 0.0, 16.0))
    assert c.covered[:, 8:].all() and not c.covered[:, :8].any()
    # the same tile as a 4 x 4 mask at 4x: same footprint, nothing new
    assert not c.feed(np.ones((4, 4), bool), Placement(8.0, 0.0, 16.0))
    # half-pixel offsets: a pixel is inside when its centre is
    w = window(Placement(0.6, 0.4, 2.0), 2, (4, 4))
    assert w.slices == (slice(0, 2), slice(1, 3))


def test_placement_for_matches_grid() -> None:
    pl = placement_for((10.0, 0.0, 20.0, 10.0), (0.0, 0.0, 40.0, 40.0), 0.5)
    assert (pl.col, pl.row, pl.size) == (20.0, 60.0, 20.0)


def test_sure_mask_accumulates_only_certain_coverage() -> None:
    c = CoverageCuller((8, 8), erosion=1)
    may = np.ones((8, 8), bool)
    sure = np.zeros((8, 8), bool)
    sure[:, :4] = True
    assert c.feed(may, Placement(0.0, 0.0, 8.0), sure)
    assert c.covered.sum() == 32
    assert c.feed(np.ones((8, 8), bool), Placement(0.0, 0.0, 8.0))


def test_composite_is_over() -> None:
    v = np.zeros((4, 4, 4), np.uint8)
    a = np.zeros((4, 4, 4), np.uint8)
    a[..., 0] = 255
    a[..., 3] = 255
    b = np.zeros((2, 2, 4), np.uint8)
    b[0, 0] = (0, 255, 0, 128)
    composite(v, a, Placement(0.0, 0.0, 4.0))
    composite(v, b, Placement(0.0, 0.0, 4.0))
    assert v[0, 0].tolist() == [127, 128, 0, 255]
    assert v[3, 3].tolist() == [255, 0, 0, 255]
    composite(v, np.zeros((2, 2, 3), np.uint8), Placement(2.0, 2.0, 2.0))   # opaque RGB
    assert v[2, 2].tolist() == [0, 0, 0, 255] and v[1, 1].tolist() == [127, 128, 0, 255]
