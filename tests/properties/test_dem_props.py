"""Properties of the Navcam DEM's NaN-aware median filter and gridding (paper III.A)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from rovermap import dem

heights = st.floats(-100, 100, allow_nan=False, width=32)
windows = st.sampled_from([1, 3, 5, 7])


@st.composite
def grids(draw, min_side=1, max_side=14):
    h = draw(st.integers(min_side, max_side))
    w = draw(st.integers(min_side, max_side))
    g = draw(arrays(np.float32, (h, w), elements=heights))
    holes = draw(arrays(np.bool_, (h, w)))
    g[holes] = np.nan
    return g


def window(g, r, c, k):
    k //= 2
    v = g[max(0, r - k):r + k + 1, max(0, c - k):c + k + 1].ravel()
    return v[~np.isnan(v)]


@settings(max_examples=60, deadline=None)
@given(grids(), windows)
def test_holes_stay_holes_and_data_stays_data(g, k):
    m = dem.median_filter_valid(g, k)
    np.testing.assert_array_equal(np.isnan(m), np.isnan(g))


@settings(max_examples=60, deadline=None)
@given(grids(), windows)
def test_values_are_between_the_window_values(g, k):
    m = dem.median_filter_valid(g, k)
    for r, c in zip(*np.nonzero(~np.isnan(g)), strict=True):
        v = window(g, r, c, k)
        assert v.min() <= m[r, c] <= v.max()
        if v.size % 2 == 1:
            assert m[r, c] in v  # an odd count picks one of the inputs


@settings(max_examples=40, deadline=None)
@given(grids(), heights, windows)
def test_a_flat_plane_stays_flat(g, z0, k):
    flat = np.where(np.isnan(g), np.nan, np.float32(z0)).astype(np.float32)
    m = dem.median_filter_valid(flat, k)
    np.testing.assert_array_equal(m, flat)


@settings(max_examples=60, deadline=None)
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-5, 5), st.floats(0.5, 50),
       st.integers(3, 11), st.integers(3, 11), st.integers(0, 10_000))
def test_a_one_cell_spike_is_removed(a, b, c, spike, r, col, seed):
    n = 15
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float64)
    plane = (a * xx * 0.02 + b * yy * 0.02 + c).astype(np.float32)
    g = plane.copy()
    rng = np.random.default_rng(seed)
    g[rng.random(g.shape) < 0.3] = np.nan  # holes anywhere but the spike
    g[r, col] = plane[r, col] + np.float32(spike)
    m = dem.median_filter_valid(g, 7)
    neigh = window(np.where(np.arange(n * n).reshape(n, n) == r * n + col, np.nan, g),
                   r, col, 7)
    if neigh.size >= 2:  # with at least two valid neighbours the spike cannot survive
        assert m[r, col] <= neigh.max()
        assert m[r, col] < g[r, col]


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(0, 60), st.just(3)),
              elements=st.floats(-0.12, 0.12, allow_nan=False)))
def test_gridding_takes_the_highest_point_of_each_cell(pts):
    g = dem.height_map(pts, size_m=0.2, cell_m=0.02, median=0)
    flat, kept = dem.grid_cells(pts, 0.2, 0.02)
    gf = g.ravel()
    for f, i in zip(flat, kept, strict=True):
        assert gf[f] >= np.float32(pts[i, 2])
        assert gf[f] in pts[kept[flat == f], 2].astype(np.float32)
    assert int((~np.isnan(g)).sum()) == len(set(flat.tolist()))
