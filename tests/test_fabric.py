"""rovermap.fabric: test vectors, validation, incremental updates and accuracy on Spirit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rovermap.errors import InputError
from rovermap.fabric import (
    CHORD_RATIO,
    anchor_arrays,
    restretch_around,
    segment_bounds,
    stretch,
    translate_only,
)
from tests.conftest import REALDATA, realdata

VECTORS = Path(__file__).parent / "data" / "fabric_vectors.json"
SPIRIT = (REALDATA / "traverse"
          / "mer2_spirit" / "MERA-MER2-Spirit_traverse_path.csv")


def _cases() -> list[dict]:
    return json.loads(VECTORS.read_text())["cases"]


@pytest.mark.parametrize("case", _cases(), ids=lambda c: c["name"])
def test_vectors(case: dict) -> None:
    p = np.asarray(case["reported"]).reshape(-1, 2)
    xy = np.asarray(case["anchor_xy"]).reshape(-1, 2)
    anchors = {i: tuple(v) for i, v in zip(case["anchor_idx"], xy, strict=True)}
    out = stretch(p, anchors, chord_ratio=tuple(case["chord_ratio"]))
    np.testing.assert_allclose(out.ravel(), case["expected"], rtol=0, atol=1e-9)


def test_vectors_small_and_use_default_ratio() -> None:
    assert VECTORS.stat().st_size < 200_000
    assert tuple(_cases()[0]["chord_ratio"]) == CHORD_RATIO


def test_straight_drive_is_rotation_plus_stretch() -> None:
    p = np.column_stack([np.linspace(0, 10, 11), np.zeros(11)])
    out = stretch(p, {10: (0.0, 20.0)})  # rotated 90 degrees, doubled
    np.testing.assert_allclose(out, np.column_stack([np.zeros(11), np.linspace(0, 20, 11)]),
                               atol=1e-12)


def test_short_chord_does_not_fling_points() -> None:
    # 20 m out and back to 0.2 m from the start; the end is corrected by 2 m
    out_leg = np.column_stack([np.linspace(0, 20, 21), np.zeros(21)])
    back = np.column_stack([np.linspace(19, 0.2, 20), np.zeros(20)])
    p = np.concatenate([out_leg, back])
    anchors = {40: (0.2, 2.0)}
    literal = stretch(p, anchors, chord_ratio=(0.0, 0.0))
    robust = stretch(p, anchors)
    assert np.hypot(*(literal - p).T).max() > 150      # the literal formula explodes
    assert np.hypot(*(robust - p).T).max() <= 2.0 + 1e-9  # the translation never exceeds it


@pytest.mark.parametrize("bad, anchors, msg", [
    (np.zeros((3, 3)), {}, "shape"),
    ([[0, 0], [np.nan, 1]], {}, "index 1"),
    ([[0, 0], [1, 1]], {2: (0, 0)}, "out of range"),
    ([[0, 0], [1, 1]], {-1: (0, 0)}, "out of range"),
    ([[0, 0], [1, 1]], {1: (np.inf, 0)}, "not finite"),
    ([[0, 0], [1, 1]], {1: (1,)}, "pair"),
    ([[0, 0], [1, 1]], {1.5: (1, 1)}, "integer"),
    ([["a", "b"]], {}, "numeric"),
])
def test_bad_input(bad: object, anchors: dict, msg: str) -> None:
    with pytest.raises(InputError, match=msg):
        stretch(bad, anchors)


def test_empty_path() -> None:
    assert stretch(np.zeros((0, 2)), {}).shape == (0, 2)


def test_segment_bounds_and_anchor_arrays() -> None:
    _, idx, xy = anchor_arrays(np.zeros((5, 2)), {3: (1, 1), 1: (2, 2)})
    assert idx.tolist() == [0, 1, 3]
    assert xy.tolist() == [[0, 0], [2, 2], [1, 1]]
    assert segment_bounds(5, idx).tolist() == [0, 1, 1, 2, 2]


def test_restretch_around_matches_full_recompute() -> None:
    rng = np.random.default_rng(3)
    p = np.cumsum(rng.normal(size=(2000, 2)) + np.array([1.0, 0.0]), axis=0)
    anchors = {int(i): tuple(p[i] + rng.normal(size=2)) for i in range(100, 2000, 100)}
    _, idx, xy = anchor_arrays(p, anchors)
    out = stretch(p, anchors)
    before = out.copy()
    k = 7
    xy[k] += (3.0, -2.0)
    lo, hi = restretch_around(p, out, idx, xy, int(idx[k]))
    assert (lo, hi) == (int(idx[k - 1]), int(idx[k + 1]))
    full = stretch(p, {int(i): tuple(v) for i, v in zip(idx, xy, strict=True)})
    np.testing.assert_allclose(out, full, atol=1e-9)
    assert np.array_equal(out[:lo], before[:lo]) and np.array_equal(out[hi:], before[hi:])
    xy[-1] += (5.0, 5.0)
    assert restretch_around(p, out, idx, xy, int(idx[-1]))[1] == len(p)
    np.testing.assert_allclose(
        out, stretch(p, {int(i): tuple(v) for i, v in zip(idx, xy, strict=True)}), atol=1e-9)
    with pytest.raises(InputError, match="not an anchor"):
        restretch_around(p, out, idx, xy, 150)


def test_translate_only() -> None:
    out = translate_only([[0, 0], [1, 0], [2, 0], [3, 0]], {2: (2, 5)})
    assert out.tolist() == [[0, 0], [1, 0], [2, 5], [3, 5]]


@pytest.fixture(scope="module")
def spirit() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    realdata(SPIRIT)
    from rovermap.traverse import read_traverse_with_site

    trav, _ = read_traverse_with_site(SPIRIT, site=None)
    assert trav.corrected_xy is not None
    return trav.xy, trav.corrected_xy, trav.site


@pytest.mark.parametrize("every", [1, 5, 20])
def test_spirit_fabric_beats_translation(spirit: tuple, every: int) -> None:
    """Anchors at the first drive of every Nth site: p95 better, max within 2x translation."""
    rep, cor, site = spirit
    first = np.concatenate([[0], np.nonzero(site[1:] != site[:-1])[0] + 1])
    idx = first[::every]
    anchors = {int(i): tuple(cor[i]) for i in idx}
    other = np.ones(len(rep), dtype=bool)
    other[idx] = False
    ef = np.hypot(*(stretch(rep, anchors) - cor)[other].T)
    et = np.hypot(*(translate_only(rep, anchors) - cor)[other].T)
    assert np.isfinite(ef).all()
    assert np.percentile(ef, 95) < np.percentile(et, 95)
    assert ef.max() <= 2 * et.max()
