"""A small project: a site near Gale-like coordinates, a 9-point traverse, 4 Navcam locations."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rovermap.body import SiteFrame
from rovermap.models import Traverse
from rovermap.project import Project

LAT0, LON0 = -1.95, 354.47
REPORTED = np.array([[0, 0], [8, 3], [15, 9], [22, 14], [30, 15], [41, 22], [50, 31],
                     [57, 33], [66, 40]], dtype=float)
PAIRS = [4, 0, 0, 5, 0, 3, 0, 0, 6]
LOCATIONS = [0, 3, 5, 8]


@pytest.fixture
def project(tmp_path: Path) -> Project:
    p = Project(tmp_path / "site")
    p.set_site(SiteFrame.from_reference(LAT0, LON0), name="Test Crater")
    p.set_traverse(Traverse.from_xy(
        REPORTED, sol=[10, 10, 10, 11, 11, 12, 12, 12, 13], site=[3, 3, 3, 3, 4, 4, 4, 5, 5],
        drive=[0, 12, 40, 88, 0, 30, 60, 0, 14], pairs=PAIRS))
    yield p
    p.close()


@pytest.fixture
def corrected() -> tuple[np.ndarray, dict[int, tuple[float, float]]]:
    """A corrected path (a smooth shift) and its anchors (locations 3 and 8)."""
    pos = REPORTED + np.column_stack([np.linspace(0, 2.5, 9), np.linspace(0, -1.25, 9)])
    return pos, {3: (float(pos[3, 0]), float(pos[3, 1])), 8: (float(pos[8, 0]), float(pos[8, 1]))}
