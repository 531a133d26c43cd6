"""Synthetic Navcam clouds: geometry, occlusion, range error, coverage, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from rovermap import dem
from rovermap.errors import InputError
from rovermap.navcam.synth import hemisphere_rocks, synthesize_cloud

from .conftest import ROCKS


def flat() -> tuple:
    return hemisphere_rocks(np.zeros((0, 3)))


def test_deterministic_and_seed_dependent(terrain):
    h, a = terrain
    p1, i1 = synthesize_cloud(h, a, (0.5, 0.5), 10.0, seed=3, size_px=96)
    p2, i2 = synthesize_cloud(h, a, (0.5, 0.5), 10.0, seed=3, size_px=96, workers=2)
    np.testing.assert_array_equal(p1, p2)
    np.testing.assert_array_equal(i1, i2)
    p3, _ = synthesize_cloud(h, a, (0.5, 0.5), 10.0, seed=4, size_px=96)
    assert not np.array_equal(p1, p3)
    assert i1.dtype == np.float32 and i1.min() >= 0 and i1.max() <= 1


def test_no_data_under_the_rover_and_within_range():
    h, a = flat()
    pts, _ = synthesize_cloud(h, a, (0.0, 0.0), 0.0, seed=0, size_px=256, n_outliers=0)
    r = np.hypot(pts[:, 0], pts[:, 1])
    assert np.percentile(r, 0.5) > 1.0          # about a metre of no data under the rover
    assert r.max() <= 20.0
    # the whole circle is covered, but for the mast's wedge behind the rover
    az = np.degrees(np.arctan2(pts[:, 0], pts[:, 1])) % 360
    hist, _ = np.histogram(az, bins=36, range=(0, 360))
    assert (hist > 0).sum() == 36
    assert not np.any((az > 174) & (az < 186))  # behind the camera: the mast


def test_range_error_grows_with_the_square_of_range():
    h, a = flat()
    pts, _ = synthesize_cloud(h, a, (0.0, 0.0), 0.0, seed=1, size_px=256, n_outliers=0)
    d = np.hypot(pts[:, 0], pts[:, 1])
    drop = 1.5 - pts[:, 2]                      # below the camera
    r = np.hypot(d, drop)                       # measured range, along the pixel's ray
    err = r - 1.5 * r / drop                    # minus the true range to the flat ground
    rel = [err[(d > a) & (d < b)].std() / ((a + b) / 2) ** 2 for a, b in ((2, 3), (9, 11))]
    assert 0.6 < rel[1] / rel[0] < 1.6          # sigma_r / r^2 is the same near and far


def test_rocks_cast_shadows_and_show_in_the_dem(terrain):
    h, a = terrain
    pts, inten = synthesize_cloud(h, a, (0.0, 0.0), 0.0, seed=2, size_px=384, n_outliers=0)
    x, y = pts[:, 0], pts[:, 1]
    # the rock at (3, 0), r = 0.4, hides the ground just behind it (east, from the rover)
    behind = (x > 3.5) & (x < 4.0) & (np.abs(y) < 0.1)
    beside = (x > 3.5) & (x < 4.0) & (np.abs(y - 1.0) < 0.1)
    assert behind.sum() == 0 and beside.sum() > 20
    g = dem.height_map(pts)
    rx, ry, rr = ROCKS[0]
    row, col = int((15 - ry) / 0.02), int((rx + 15) / 0.02)
    top = np.nanmax(g[row - 10:row + 10, col - 20:col + 3])  # the top and the near face
    want = float(h(np.array([rx]), np.array([ry]))[0] - h(np.array([0.0]), np.array([0.0]))[0])
    assert top == pytest.approx(want, abs=0.03)
    assert inten[(np.hypot(x - rx, y - ry) < rr * 0.5)].mean() > 0.7  # bright rock


def test_outliers_are_spikes():
    h, a = flat()
    clean, _ = synthesize_cloud(h, a, (0.0, 0.0), 0.0, seed=5, size_px=128, n_outliers=0)
    spiky, _ = synthesize_cloud(h, a, (0.0, 0.0), 0.0, seed=5, size_px=128, n_outliers=25)
    up = spiky[:, 2] - clean[:, 2]
    assert (up > 0.29).sum() == 25 and (up < 0).sum() == 0
    g = dem.height_map(spiky)
    raw = dem.height_map(spiky, median=0)
    assert np.nanmax(raw) > 0.29 and np.nanmax(g) < np.nanmax(raw)


def test_partial_coverage_follows_the_heading():
    h, a = flat()
    pts, _ = synthesize_cloud(h, a, (0.0, 0.0), 90.0, seed=6, size_px=128,
                              azimuth_range=(-30, 30), n_outliers=0)
    az = np.degrees(np.arctan2(pts[:, 0], pts[:, 1]))
    assert np.all((az > 55) & (az < 125))  # heading east, +-30 degrees (and range noise)


def test_bad_arguments():
    h, a = flat()
    with pytest.raises(InputError):
        synthesize_cloud(h, a, (0, 0), 0, seed=0, size_px=1)
    with pytest.raises(InputError):
        synthesize_cloud(h, a, (0, 0), 0, seed=0, azimuth_range=(10, 10))


def _sampler(h, a):
    return lambda x, y: (h(x, y), a(x, y))


def test_terrain_grids_match_the_exact_march(terrain):
    """sample= (terrain grids, bilinear) gives the cloud of the exact march, within the
    grids' cells: same coverage, the same DEM to a centimetre near the rover."""
    h, a = terrain
    kw = {"seed": 2, "size_px": 256, "n_outliers": 0}
    exact, ie = synthesize_cloud(h, a, (0.0, 0.0), 0.0, **kw)
    fast, i_f = synthesize_cloud(h, a, (0.0, 0.0), 0.0, sample=_sampler(h, a), **kw)
    assert abs(len(fast) - len(exact)) < 0.01 * len(exact)
    ge, gf = dem.height_map(exact), dem.height_map(fast)
    both = np.isfinite(ge) & np.isfinite(gf)
    assert both.sum() > 0.95 * np.isfinite(ge).sum()
    rows, cols = np.indices(ge.shape)
    near = both & (np.hypot(rows - 750, cols - 750) * 0.02 < 5.0)
    assert np.median(np.abs(ge - gf)[near]) < 0.01
    # the rock at (3, 0) still hides the ground behind it and is bright
    x, y = fast[:, 0], fast[:, 1]
    assert (((x > 3.5) & (x < 4.0) & (np.abs(y) < 0.1)).sum()) == 0
    assert i_f[np.hypot(x - 3.0, y) < 0.2].mean() > 0.7
    assert abs(float(i_f.mean()) - float(ie.mean())) < 0.01


def test_terrain_grids_partial_panorama_deterministic(terrain):
    h, a = terrain
    kw = {"seed": 7, "size_px": 96, "azimuth_range": (30.0, 120.0), "sample": _sampler(h, a)}
    p1, i1 = synthesize_cloud(h, a, (1.0, -2.0), 45.0, **kw)
    p2, i2 = synthesize_cloud(h, a, (1.0, -2.0), 45.0, workers=2, **kw)
    np.testing.assert_array_equal(p1, p2)
    np.testing.assert_array_equal(i1, i2)
    az = (np.degrees(np.arctan2(p1[:, 0], p1[:, 1])) - 45.0) % 360
    assert az.min() >= 29.9 and az.max() <= 120.1
