"""The demo traverse: drift, numbering, Navcam spacing and pairs, --long and --dense."""

from __future__ import annotations

import numpy as np
import pytest

from rovermap.demo.terrain import Terrain
from rovermap.demo.traverse import (
    DENSE_NAVCAM,
    LONG_NAVCAM,
    LONG_POINTS,
    DemoTraverse,
    drive_errors,
    generate_traverse,
)


def test_deterministic(terrain: Terrain, traverse: DemoTraverse) -> None:
    again = generate_traverse(terrain, seed=0)
    assert np.array_equal(again.true_xy, traverse.true_xy)
    assert np.array_equal(again.reported_xy, traverse.reported_xy)
    other = generate_traverse(terrain, seed=1)
    assert len(other) != len(traverse) or not np.allclose(other.true_xy, traverse.true_xy)


def test_default_size(traverse: DemoTraverse) -> None:
    length = np.hypot(*np.diff(traverse.true_xy, axis=0).T).sum()
    assert 1000 <= length <= 2000
    assert 30 <= traverse.navcam_idx.size <= 60


def test_point_spacing(traverse: DemoTraverse) -> None:
    step = np.hypot(*np.diff(traverse.reported_xy, axis=0).T)
    assert step.min() >= 0.5 - 1e-9 and step.max() <= 1.0 + 1e-9


def test_drift_about_ten_percent(terrain: Terrain) -> None:
    errs = []
    for seed in range(4):
        tr = generate_traverse(terrain, seed=seed)
        length, err = drive_errors(tr.true_xy, tr.reported_xy, tr.drive_index)
        assert (length > 5).all()
        errs.append(err)
    e = np.concatenate(errs)
    assert 0.07 <= e.mean() <= 0.14, e.mean()
    assert (e > 0.3).any()  # occasional high-slip drives


def test_avoids_crater_interiors(terrain: Terrain, traverse: DemoTraverse) -> None:
    c = terrain.craters
    big = c["diameter"] >= 5
    d = np.hypot(traverse.true_xy[:, 0, None] - c["x"][big][None],
                 traverse.true_xy[:, 1, None] - c["y"][big][None])
    assert (d >= c["diameter"][big][None] / 2).all()


def test_smooth_headings(traverse: DemoTraverse) -> None:
    """Within a drive the heading turns by at most a bounded curvature (arcs)."""
    same = np.diff(traverse.drive_index) == 0
    dh = (np.diff(traverse.true_heading) + 180) % 360 - 180
    assert np.abs(dh[same]).max() <= 15.0


def test_mer_numbering(traverse: DemoTraverse) -> None:
    sd = set(zip(traverse.site.tolist(), traverse.drive.tolist(), strict=True))
    assert len(sd) == len(traverse)  # the rover motion counter is unique per point
    assert (np.diff(traverse.sol) >= 0).all() and (np.diff(traverse.site) >= 0).all()
    assert traverse.site.max() >= 5
    new_site = np.flatnonzero(np.diff(traverse.site) > 0) + 1
    assert (traverse.drive[new_site] == 0).all()
    assert set(new_site.tolist()) <= set(traverse.navcam_idx.tolist())


def test_navcam_spacing_and_pairs(traverse: DemoTraverse) -> None:
    nav = traverse.navcam_idx
    assert (traverse.pairs[nav] >= 3).all()
    others = np.setdiff1d(np.arange(len(traverse)), nav)
    assert traverse.pairs[others].max() <= 2
    gap = np.hypot(*np.diff(traverse.reported_xy[nav], axis=0).T)
    assert 10 <= np.median(gap) <= 60
    assert gap.max() <= 100
    a = traverse.azimuth
    assert ((a[:, 1] - a[:, 0] > 0) & (a[:, 1] - a[:, 0] <= 360)).all()


@pytest.mark.slow
def test_long_counts() -> None:
    t = Terrain(0, 2048.0)
    tr = generate_traverse(t, seed=0, long=True)
    assert len(tr) >= LONG_POINTS
    assert tr.navcam_idx.size >= LONG_NAVCAM
    assert (np.abs(tr.true_xy) < 1024).all()


def test_dense_campaign(terrain: Terrain) -> None:
    tr = generate_traverse(terrain, seed=0, dense=True)
    assert tr.dense_box is not None
    x0, y0, x1, y1 = tr.dense_box
    assert x1 - x0 <= 200 + 1e-6 and y1 - y0 <= 200 + 1e-6
    p = tr.true_xy[tr.navcam_idx]
    inside = (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
    assert inside.sum() >= 300
    assert tr.dense.sum() >= DENSE_NAVCAM
    width = tr.azimuth[tr.dense, 1] - tr.azimuth[tr.dense, 0]
    assert (width < 360).mean() > 0.5  # many partial mosaics
    vic = next(c for c in terrain.named_craters if c["name"] == "Victoria")
    rho = np.hypot(p[tr.dense, 0] - vic["x"], p[tr.dense, 1] - vic["y"]) / (vic["diameter"] / 2)
    assert np.median(rho) < 1.3  # on the crater wall / rim
