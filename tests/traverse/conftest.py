"""Fixtures: a site near Gusev and small synthetic traverses written in every format."""

from __future__ import annotations

import numpy as np
import pytest

from rovermap.body import SiteFrame
from tests.conftest import REALDATA

REAL = REALDATA / "traverse"
SPIRIT_DIR = REAL / "mer2_spirit"
PERSEVERANCE = REAL / "m2020_perseverance" / "M20_waypoints_sol1110_all.json"


@pytest.fixture
def site() -> SiteFrame:
    return SiteFrame.from_reference(lat=-14.57, lon=175.47)


@pytest.fixture
def points(site: SiteFrame) -> dict[str, np.ndarray]:
    """Six positions in site metres with their lon/lat, sols, sites, drives, z, heading."""
    xy = np.array([[0.0, 0.0], [5.0, 1.0], [12.0, 4.5], [12.0, 4.5], [20.0, -3.0],
                   [31.5, -7.25]])
    lon, lat = site.from_lonlat(0, 0)  # warm-up; real values below
    lon, lat = site.to_lonlat(xy[:, 0], xy[:, 1])
    return {
        "xy": xy, "lon": np.asarray(lon), "lat": np.asarray(lat),
        "sol": np.array([1, 1, 2, 2, 3, 3]), "site": np.array([1, 1, 1, 2, 2, 2]),
        "drive": np.array([0, 10, 20, 0, 8, 30]), "z": np.array([0.0, 0.1, 0.3, 0.3, -0.2, 0.5]),
        "heading": np.array([0.0, 45.0, 90.0, 90.0, 180.0, 270.0]),
        "pairs": np.array([4, 0, 2, 0, 0, 6]),
    }
