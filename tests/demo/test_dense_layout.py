"""The dense-campaign layout: Spirit's Home Plate steps and turns, kept in its box."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from rovermap.demo.campaign import (
    QUANTILE_P,
    STEP_QUANTILES_M,
    STEP_RHO,
    TURN_QUANTILES_DEG,
    campaign_stops,
    coverage_depth,
    densest_window,
    fit_tables,
    read_positions,
    steps_and_turns,
)
from rovermap.demo.terrain import Terrain
from rovermap.demo.traverse import DENSE_NAVCAM, generate_traverse
from tests.conftest import realdata

SPIRIT = "traverse/mer2_spirit/drives.tsv"
BOX = (0.0, 0.0, 200.0, 200.0)


def _real() -> np.ndarray:
    xy = read_positions(realdata(SPIRIT))
    _, inside = densest_window(xy)
    return xy[inside]


def test_tables_reproduce_from_real_data() -> None:
    t = fit_tables(realdata(SPIRIT))
    assert t["positions"] == 271
    assert np.allclose(t["steps"], STEP_QUANTILES_M, atol=1e-4)
    assert np.allclose(t["turns_deg"], TURN_QUANTILES_DEG, atol=0.05)
    assert t["rho"] == STEP_RHO
    assert abs(float(t["depth"]) - 14.2) < 0.1  # type: ignore[arg-type]


def test_steps_and_turns_match_spirit() -> None:
    real = _real()
    rs, rt = steps_and_turns(real)
    xy, _ = campaign_stops(3000, np.random.default_rng(0), BOX)
    s, t = steps_and_turns(xy)
    # reflection at the box keeps step lengths; two-sample KS on lengths and on turns
    assert stats.ks_2samp(s, rs).pvalue > 0.05
    assert stats.ks_2samp(t, rt).pvalue > 0.05
    assert abs(np.median(s) - np.median(rs)) < 0.3
    assert abs((s == 0).mean() - (rs == 0).mean()) < 0.05  # re-imaging from the same spot


def test_coverage_depth_of_the_same_order_as_spirit() -> None:
    real = _real()
    d_real = coverage_depth(real)
    d = [coverage_depth(campaign_stops(len(real), np.random.default_rng(s), BOX)[0])
         for s in range(6)]
    assert d_real / 2 < np.median(d) < d_real * 2, (d_real, d)
    cells = len(np.unique(np.floor(real), axis=0))
    gen = campaign_stops(len(real), np.random.default_rng(0), BOX)[0]
    assert cells / 2 < len(np.unique(np.floor(gen), axis=0)) < cells * 2


@settings(max_examples=25, deadline=None)
@given(n=st.integers(0, 400), seed=st.integers(0, 2**32 - 1),
       x0=st.floats(-1e4, 1e4), y0=st.floats(-1e4, 1e4), w=st.floats(1.0, 300.0),
       h=st.floats(1.0, 300.0))
def test_stops_stay_in_the_box(n: int, seed: int, x0: float, y0: float, w: float,
                               h: float) -> None:
    box = (x0, y0, x0 + w, y0 + h)
    xy, head = campaign_stops(n, np.random.default_rng(seed), box)
    assert xy.shape == (n, 2) and head.shape == (n,)
    assert ((xy[:, 0] >= box[0]) & (xy[:, 0] <= box[2])).all()
    assert ((xy[:, 1] >= box[1]) & (xy[:, 1] <= box[3])).all()
    assert ((head >= 0) & (head < 2 * np.pi + 1e-12)).all()


def test_step_distribution_follows_the_table() -> None:
    xy, _ = campaign_stops(20_000, np.random.default_rng(1), (0.0, 0.0, 1e5, 1e5))
    s, _ = steps_and_turns(xy)
    for p in (0.5, 0.75, 0.9):
        want = np.interp(p, QUANTILE_P, STEP_QUANTILES_M)
        assert abs(np.quantile(s, p) - want) < 0.15 * want + 0.05, p
    r = stats.spearmanr(s[:-1], s[1:])[0]
    assert 0.5 < r < 0.85  # runs of short steps, as at Home Plate


def test_blocked_stops_are_avoided_and_deterministic() -> None:
    def blocked(x: float, y: float) -> bool:
        return (x - 110) ** 2 + (y - 100) ** 2 < 8**2

    a, _ = campaign_stops(400, np.random.default_rng(3), BOX, start=(90, 100), blocked=blocked)
    b, _ = campaign_stops(400, np.random.default_rng(3), BOX, start=(90, 100), blocked=blocked)
    assert np.array_equal(a, b)
    assert not any(blocked(x, y) for x, y in a)


def test_demo_dense_leg_is_clustered() -> None:
    tr = generate_traverse(Terrain(0, 2048.0), seed=0, dense=True)
    p = tr.true_xy[tr.navcam_idx][tr.dense]
    assert p.shape[0] >= DENSE_NAVCAM >= 300
    assert coverage_depth(p) > 8  # a uniform 2-12 m walk over the box gives ~3-7
    s, _ = steps_and_turns(p)
    assert np.median(s) < 2.0 and (s < 0.05).mean() > 0.1
