"""rovermap.dem against a plain, obviously-right reference (Python loops on tiny grids)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovermap import dem
from rovermap.errors import InputError


# -- the reference: the paper's words, one loop at a time ----------------------------------------
def ref_cells(points, size_m, cell_m):
    """{(row, col): [point indices]} using the documented rule, point by point."""
    n = round(size_m / cell_m)
    half = size_m / 2
    cells: dict[tuple[int, int], list[int]] = {}
    for i, (x, y, z) in enumerate(points):
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            continue
        col = math.floor((x + half) / cell_m)
        row = math.floor((half - y) / cell_m)
        if 0 <= col < n and 0 <= row < n:
            cells.setdefault((row, col), []).append(i)
    return n, cells


def ref_height_map(points, size_m, cell_m, median):
    n, cells = ref_cells(points, size_m, cell_m)
    grid = np.full((n, n), np.nan, dtype=np.float32)
    for (r, c), idx in cells.items():
        grid[r, c] = np.float32(max(points[i][2] for i in idx))
    if not median or median == 1:
        return grid
    k = median // 2
    out = np.full((n, n), np.nan, dtype=np.float32)
    for r in range(n):
        for c in range(n):
            if np.isnan(grid[r, c]):
                continue
            vals = [grid[rr, cc]
                    for rr in range(max(0, r - k), min(n, r + k + 1))
                    for cc in range(max(0, c - k), min(n, c + k + 1))
                    if not np.isnan(grid[rr, cc])]
            out[r, c] = np.median(np.array(vals, dtype=np.float32))
    return out


def ref_overhead(points, inten_u8, size_m, cell_m):
    n, cells = ref_cells(points, size_m, cell_m)
    img = np.zeros((n, n, 2), dtype=np.uint8)
    for (r, c), idx in cells.items():
        best = idx[0]
        for i in idx[1:]:
            if points[i][2] > points[best][2]:
                best = i
        img[r, c] = (inten_u8[best], 255)
    return img


def random_cloud(rng, n, size_m, *, quantum=None):
    """Points over (and a little beyond) the square; some on cell edges, NaNs and ties."""
    h = size_m / 2
    pts = rng.uniform(-h * 1.1, h * 1.1, (n, 3))
    pts[:, 2] = rng.normal(0, 1, n)
    if quantum:  # snap some x/y to cell edges, z to a few values (ties)
        k = n // 3
        pts[:k, :2] = np.round(pts[:k, :2] / quantum) * quantum
        pts[:k, 2] = np.round(pts[:k, 2])
    pts[rng.random(n) < 0.02, rng.integers(0, 3)] = np.nan
    return pts


@pytest.mark.parametrize(("size_m", "cell_m", "median", "n", "seed"), [
    (0.3, 0.02, 7, 300, 0),
    (0.3, 0.02, 7, 60, 1),      # sparse: many windows with few (and even) counts
    (0.2, 0.01, 5, 250, 2),
    (1.0, 0.1, 3, 40, 3),
    (0.22, 0.02, 7, 2000, 4),   # dense: every cell, many points per cell
    (0.5, 0.05, 1, 50, 5),
    (0.5, 0.05, 0, 50, 6),
    (0.16, 0.02, 9, 100, 7),    # window wider than the grid
])
def test_height_map_equals_reference(size_m, cell_m, median, n, seed):
    rng = np.random.default_rng(seed)
    pts = random_cloud(rng, n, size_m, quantum=cell_m)
    got = dem.height_map(pts, size_m=size_m, cell_m=cell_m, median=median)
    want = ref_height_map(pts.tolist(), size_m, cell_m, median)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, want)  # bit-exact, NaN at the same places


def test_median_chunks_and_threads_change_nothing():
    rng = np.random.default_rng(11)
    g = rng.normal(size=(60, 70)).astype(np.float32)
    g[rng.random(g.shape) < 0.4] = np.nan
    a = dem.median_filter_valid(g, 7, workers=1)
    b = dem.median_filter_valid(g, 7, workers=3, chunk=37)
    c = dem.median_filter_valid(g, 7, workers=1, chunk=1)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)


def test_overhead_equals_reference():
    rng = np.random.default_rng(3)
    pts = random_cloud(rng, 400, 0.2, quantum=0.01)
    inten = rng.integers(0, 256, len(pts)).astype(np.uint8)
    got = dem.overhead_image(pts, inten, size_m=0.2, cell_m=0.01)
    np.testing.assert_array_equal(got, ref_overhead(pts.tolist(), inten, 0.2, 0.01))


def test_dem_and_overhead_is_both():
    rng = np.random.default_rng(4)
    pts = random_cloud(rng, 500, 0.4)
    inten = rng.random(len(pts))
    d, im = dem.dem_and_overhead(pts, inten, size_m=0.4, dem_cell_m=0.02, image_cell_m=0.01)
    np.testing.assert_array_equal(d, dem.height_map(pts, 0.4, 0.02))
    np.testing.assert_array_equal(im, dem.overhead_image(pts, inten, 0.4, 0.01))


def test_edges_belong_to_their_cell_and_the_far_edges_are_dropped():
    # 2 x 2 cells of 1 m: x in [-1, 1), y in (-1, 1]
    pts = np.array([
        [-1.0, 1.0, 1.0],    # NW corner: row 0, col 0
        [0.0, 0.0, 2.0],     # the centre is the NW corner of cell (1, 1)
        [1.0, 0.5, 9.0],     # east edge: dropped
        [0.5, -1.0, 9.0],    # south edge: dropped
        [-0.5, 0.0, 3.0],    # on the row line y=0: row 1 (north edge of row 1)
    ])
    g = dem.height_map(pts, size_m=2.0, cell_m=1.0, median=0)
    np.testing.assert_array_equal(g, np.array([[1.0, np.nan], [3.0, 2.0]], np.float32))


def test_even_count_is_the_mean_of_the_middle_two():
    g = np.array([[1.0, 2.0], [10.0, np.nan]], np.float32)
    m = dem.median_filter_valid(g, 3)
    np.testing.assert_array_equal(m, np.array([[2.0, 2.0], [2.0, np.nan]], np.float32))
    g2 = np.array([[1.0, 4.0]], np.float32)
    assert dem.median_filter_valid(g2, 3).tolist() == [[2.5, 2.5]]


def test_default_grid_is_the_papers():
    pts = np.array([[0.0, 0.0, 0.0], [14.99, -14.99, 1.0], [-15.0, 15.0, 2.0]])
    g = dem.height_map(pts)
    assert g.shape == (1500, 1500)
    assert g[750, 750] == 0.0 and g[1499, 1499] == 1.0 and g[0, 0] == 2.0
    assert int((~np.isnan(g)).sum()) == 3
    im = dem.overhead_image(pts, np.array([1, 2, 3], np.uint8))
    assert im.shape == (3000, 3000, 2) and im[1500, 1500].tolist() == [1, 255]


def test_colour_overhead_is_rgba():
    pts = np.array([[0.0, 0.0, 0.0]])
    im = dem.overhead_image(pts, np.array([[10, 20, 30]], np.uint8), size_m=0.02, cell_m=0.01)
    assert im.shape == (2, 2, 4) and im[1, 1].tolist() == [10, 20, 30, 255]
    assert im[0, 0].tolist() == [0, 0, 0, 0]


def test_intensity_scaling():
    pts = np.zeros((1, 3))
    one = lambda v: dem.overhead_image(pts, v, 0.02, 0.01)[1, 1, 0]  # noqa: E731
    assert one(np.array([1.0])) == 255 and one(np.array([0.5])) == 128
    assert one(np.array([np.nan])) == 0 and one(np.array([7.0])) == 255
    assert one(np.array([65535], np.uint16)) == 255


@pytest.mark.parametrize(("args", "msg"), [
    ((np.zeros((3, 2)),), "(n, 3)"),
    ((np.zeros((3, 3)), 1.0, 0.3), "whole number"),
    ((np.zeros((3, 3)), 1.0, 0.0), "positive"),
])
def test_bad_input(args, msg):
    with pytest.raises(InputError, match=msg.replace("(", r"\(").replace(")", r"\)")):
        dem.height_map(*args)


def test_bad_median_window():
    with pytest.raises(InputError, match="odd"):
        dem.height_map(np.zeros((1, 3)), 1.0, 0.5, median=4)


def test_empty_cloud():
    g = dem.height_map(np.zeros((0, 3)), 1.0, 0.5)
    assert g.shape == (2, 2) and np.isnan(g).all()


def test_hillshade_lights_slopes_facing_the_sun():
    x = np.arange(20) * 0.02
    east_up = np.tile(x, (20, 1)).astype(np.float32)       # rises eastward: faces west
    hs_w = dem.hillshade(east_up, 0.02, azimuth_deg=270.0, altitude_deg=45.0)
    hs_e = dem.hillshade(east_up, 0.02, azimuth_deg=90.0, altitude_deg=45.0)
    assert hs_w[10, 10] > hs_e[10, 10]
    north_up = np.tile(-x[:, None], (1, 20)).astype(np.float32)  # rows go south: rises north
    assert dem.hillshade(north_up, 0.02, azimuth_deg=180.0)[10, 10] > \
        dem.hillshade(north_up, 0.02, azimuth_deg=0.0)[10, 10]
    holes = east_up.copy()
    holes[5, 5] = np.nan
    hs = dem.hillshade(holes, 0.02)
    assert hs[5, 5] == 0 and hs[4, 4] == 0 and hs[10, 10] > 0
