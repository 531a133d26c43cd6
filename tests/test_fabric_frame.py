"""What the fabric stretch assumes of the frame (fabric.py, "What the stretch assumes of the
frame"): in a site frame with true scale at the site, a correction that only rotates a segment
keeps its ground lengths to 0.1 % up to 1 km north-south at 70 N."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovermap.body import SiteFrame
from rovermap.fabric import stretch


def _rotated_anchor(reported: np.ndarray, deg: float) -> dict[int, np.ndarray]:
    """Anchor the last point where a rotation by ``deg`` about the first puts it."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    d = reported[-1] - reported[0]
    return {len(reported) - 1: reported[0] + np.array([c * d[0] - s * d[1],
                                                       s * d[0] + c * d[1]])}


@pytest.mark.parametrize(("lat", "extent", "tol"), [
    (-14.6, 2000.0, 2e-4), (-4.6, 2000.0, 1e-4), (18.4, 2000.0, 2.5e-4), (70.0, 1000.0, 1e-3)])
def test_rotation_keeps_ground_lengths(lat: float, extent: float, tol: float) -> None:
    site = SiteFrame.from_reference(lat=lat, lon=10.0)
    # a nearly straight path (chord ratio > 0.9: the pure rotation, no blend) over `extent`
    # metres north, in ground metres placed in the frame
    t = np.linspace(0, 1, 101)
    ground = np.column_stack([0.02 * extent * np.sin(6 * t), extent * t])
    reported = site.place_ground((0.0, 0.0), ground)
    corrected = stretch(reported, _rotated_anchor(reported, 7.0))
    before = site.ground_distance(*reported[:-1].T, *reported[1:].T)
    after = site.ground_distance(*corrected[:-1].T, *corrected[1:].T)
    assert np.abs(after / before - 1).max() < tol
    # the first-order bound of the docstring: tan(lat) * extent / R (plus rounding)
    assert np.abs(after / before - 1).max() < 2 * math.tan(math.radians(abs(lat))) * \
        extent / site.body.radius_m + 1e-6
