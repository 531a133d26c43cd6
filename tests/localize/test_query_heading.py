"""The query tool reads a location's Navcam DEM rotated with its correction's heading."""

from __future__ import annotations

import numpy as np
import pytest

from rovermap import corrections
from rovermap.localize import run
from rovermap.navcam.products import write_dem_tif
from rovermap.navcam.query import query_height
from rovermap.project import Project

from .conftest import Site


def test_heights_follow_the_heading(fresh_site: Site) -> None:
    project = Project(fresh_site.root)
    site = project.require_site()
    n = 1500
    off = (np.arange(n) + 0.5 - n / 2) * 0.02
    north = np.tile(off[::-1, None], (1, n)).astype(np.float32)  # height = metres north
    rep = fresh_site.reported_xy[2]
    write_dem_tif(fresh_site.root / "navcam" / "2" / "dem.tif", north, site,
                  float(rep[0]), float(rep[1]))
    pos, _ = corrections.current_positions(project)
    q = query_height(project, pos, float(pos[2, 0]), float(pos[2, 1]) + 5.0)
    assert q is not None and q["point"] == 2 and q["height"] == pytest.approx(5.0, abs=0.03)
    # a correction to heading reported + 90 turns the mosaic 90 deg clockwise: the DEM's
    # north now lies east of the location
    corrections.move(project, 2, (float(pos[2, 0]), float(pos[2, 1])), user="t",
                     base_version=None, heading_deg=180.0)
    assert run.mosaic_rotations(project) == {2: pytest.approx(90.0)}
    pos, _ = corrections.current_positions(project)
    q = query_height(project, pos, float(pos[2, 0]) + 5.0, float(pos[2, 1]))
    assert q is not None and q["height"] == pytest.approx(5.0, abs=0.03)
    q = query_height(project, pos, float(pos[2, 0]), float(pos[2, 1]) + 5.0)
    assert q is not None and abs(q["height"]) < 0.05
