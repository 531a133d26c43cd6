"""Property tests of the fabric stretch (paper III.B)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rovermap.fabric import stretch

coord = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)


@st.composite
def paths(draw: st.DrawFn, min_size: int = 1, max_size: int = 60) -> np.ndarray:
    n = draw(st.integers(min_size, max_size))
    steps = draw(st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20)),
                          min_size=n, max_size=n))
    start = draw(st.tuples(coord, coord))
    p = np.cumsum(np.asarray(steps, dtype=np.float64), axis=0) + start
    if draw(st.booleans()):  # sometimes repeat points (turns in place, 100 % slip)
        rep = draw(st.lists(st.integers(0, n - 1), max_size=n))
        for i in rep:
            if i > 0:
                p[i] = p[i - 1]
    return p


@st.composite
def path_and_anchors(draw: st.DrawFn) -> tuple[np.ndarray, dict[int, tuple[float, float]]]:
    p = draw(paths())
    n = len(p)
    idx = draw(st.sets(st.integers(0, n - 1), max_size=min(n, 10)))
    anchors = {}
    for i in idx:
        off = draw(st.tuples(st.floats(-50, 50), st.floats(-50, 50)))
        anchors[i] = (float(p[i, 0] + off[0]), float(p[i, 1] + off[1]))
    return p, anchors


@settings(max_examples=200, deadline=None)
@given(path_and_anchors(), st.sampled_from([(0.5, 0.9), (0.0, 0.0), (0.3, 0.3)]))
def test_anchors_land_and_no_nan(pa: tuple, ratio: tuple[float, float]) -> None:
    p, anchors = pa
    out = stretch(p, anchors, chord_ratio=ratio)
    assert out.shape == p.shape
    assert np.isfinite(out).all()
    for i, (x, y) in anchors.items():
        assert abs(out[i, 0] - x) <= 1e-9 and abs(out[i, 1] - y) <= 1e-9
    if 0 not in anchors:
        assert np.array_equal(out[0], p[0])


def _rot(v: np.ndarray, ang: float) -> np.ndarray:
    c, s = math.cos(ang), math.sin(ang)
    return np.column_stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]])


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])


@settings(max_examples=150, deadline=None)
@given(
    paths(min_size=3, max_size=40),
    st.tuples(st.floats(-30, 30), st.floats(-30, 30)),
    st.lists(st.tuples(st.floats(-40, 40), st.floats(-40, 40)), min_size=1, max_size=8),
)
def test_path_independence_per_event(p: np.ndarray, a_off: tuple, drags: list) -> None:
    """The paper's per-drag-event rotate(-theta1) / stretch along AB_orig / rotate(theta2),
    applied to the points of segment AB for a random drag sequence, ends where a direct drop
    (the literal formula) does."""
    n = len(p)
    a, b = 0, n - 1
    oa, ob = p[a], p[b]
    d = ob - oa
    if np.hypot(*d) < 1.0:
        return
    ca = oa + np.asarray(a_off)
    # state before B is dragged: the segment moved rigidly with A
    pts = p[a:b + 1] + (ca - oa)
    b_orig = pts[-1] - ca
    u = b_orig / np.hypot(*b_orig)
    prev = b_orig.copy()
    final = None
    for dx, dy in drags:
        cur = b_orig + np.array([dx, dy])
        if np.hypot(*cur) < 1e-3:
            continue
        v = pts - ca
        v = _rot(v, -_angle(b_orig, prev))                        # rotate by -theta1
        f = np.hypot(*cur) / np.hypot(*prev)                       # stretch along AB_orig
        v = v + (f - 1.0) * (v @ u)[:, None] * u
        v = _rot(v, _angle(b_orig, cur))                           # rotate by theta2
        pts = ca + v
        prev, final = cur, ca + cur
    if final is None:
        return
    direct = stretch(p, {a: tuple(ca), b: tuple(final)}, chord_ratio=(0.0, 0.0))
    scale = 1.0 + np.abs(p).max() * 1e-12
    np.testing.assert_allclose(pts, direct[a:b + 1], atol=1e-6 * scale)


@settings(max_examples=150, deadline=None)
@given(paths(min_size=8, max_size=60), st.data())
def test_segment_unaffected_by_corrections_elsewhere(p: np.ndarray, data: st.DataObject) -> None:
    n = len(p)
    a = data.draw(st.integers(1, n - 3))
    b = data.draw(st.integers(a + 1, n - 2))
    base = {a: (p[a, 0] + 1.0, p[a, 1] - 2.0), b: (p[b, 0] - 3.0, p[b, 1] + 0.5)}
    others = data.draw(st.dictionaries(
        st.one_of(st.integers(0, a - 1), st.integers(b + 1, n - 1)),
        st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)), max_size=5))
    one = stretch(p, base)
    two = stretch(p, {**others, **base})
    np.testing.assert_allclose(one[a:b + 1], two[a:b + 1], rtol=0, atol=1e-9)
