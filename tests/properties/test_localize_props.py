"""Registration recovers a known shift and rotation of a synthetic texture (issue 13)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from rovermap.localize.register import Window, masked_ncc, register, rotate_template

_RNG = np.random.default_rng(11)
_BASE = ndimage.gaussian_filter(_RNG.random((320, 320)), 1.5)
_WIN = Window(_BASE, 0.25, -40.0, 40.0)


def _mosaic(x: float, y: float, err: float, cell: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """The texture seen from (x, y) with its cloud turned by ``err`` degrees clockwise."""
    n = int(30.0 / cell)
    off = (np.arange(n) + 0.5 - n / 2) * cell
    qx, qy = np.meshgrid(off, -off)
    a = np.radians(err)
    v = _WIN.sample(x + qx * np.cos(a) - qy * np.sin(a), y + qx * np.sin(a) + qy * np.cos(a))
    r = np.hypot(qx, qy)
    ok = np.isfinite(v) & (r > 1.0)
    return np.nan_to_num(v), ok


@pytest.mark.slow
@settings(max_examples=12, deadline=None)
@given(dx=st.floats(-6.0, 6.0), dy=st.floats(-6.0, 6.0), err=st.floats(-5.0, 5.0))
def test_known_shift_and_rotation_recovered(dx: float, dy: float, err: float) -> None:
    img, ok = _mosaic(dx, dy, err)
    r = register(img, ok, 0.1, _WIN, (0.0, 0.0), radius_m=8.0, max_heading_deg=6.0)
    assert np.hypot(r.x - dx, r.y - dy) < 0.1, (r, dx, dy)
    assert abs(r.heading_deg + err) < 0.3, (r, err)
    assert r.confident


@settings(max_examples=20, deadline=None)
@given(r0=st.integers(0, 20), c0=st.integers(0, 20), gain=st.floats(0.1, 10.0),
       bias=st.floats(-5.0, 5.0), hole=st.integers(0, 6))
def test_masked_ncc_peaks_at_the_placement(r0: int, c0: int, gain: float, bias: float,
                                           hole: int) -> None:
    """NCC is 1 exactly where the template was cut, whatever its gain, offset and mask."""
    im = _BASE[:40, :40]
    t = gain * im[r0:r0 + 20, c0:c0 + 20] + bias
    m = np.ones((20, 20), bool)
    m[5:5 + hole, 5:5 + hole] = False
    s = masked_ncc(im, t, m)
    assert np.unravel_index(int(np.argmax(s)), s.shape) == (r0, c0)
    assert abs(float(s.max()) - 1.0) < 1e-6
    assert float(s.max()) <= 1.0 + 1e-9 and float(s.min()) >= -1.0 - 1e-9


@settings(max_examples=20, deadline=None)
@given(a=st.floats(-180.0, 180.0))
def test_rotation_round_trip(a: float) -> None:
    """Rotating by a then -a gives back the template (inside, away from the edges)."""
    t = ndimage.gaussian_filter(_RNG.random((64, 64)), 3.0)
    m = np.ones((64, 64), bool)
    r1, m1 = rotate_template(t, m, 1.0, a, 1.0, 64)
    r2, m2 = rotate_template(r1, m1, 1.0, -a, 1.0, 64)
    yy, xx = np.mgrid[0:64, 0:64]
    inner = np.hypot(yy - 31.5, xx - 31.5) < 20
    assert np.abs(r2 - t)[inner & m2].max() < 0.08 * float(np.ptp(t))
