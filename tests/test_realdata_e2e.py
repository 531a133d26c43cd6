"""A user's first session on real data: the Gale DEM, Curiosity's sol-1051 waypoint, ChemCam.

Runs the real CLI in a subprocess (as a user would) on `shared/realdata`, then checks the
query tool's elevation and the exported coordinates against the published values.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pyogrio
import pytest

from rovermap.project import Project
from rovermap.raster import query_layers
from tests.conftest import realdata


def rovermap(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rovermap", *args], capture_output=True,
                          text=True, check=True)


@pytest.mark.slow
def test_gale_dem_waypoint_and_targets(tmp_path):
    mission = "orbital/msl_gale_mmgis_test_mission"
    dem = realdata(f"{mission}/Data/missionDEM.tif")
    waypoint = realdata(f"{mission}/Layers/Waypoints/waypoints.json")
    targets = realdata(f"{mission}/Layers/ChemCam/chemcam.json")
    data = str(tmp_path / "gale")
    rovermap("--data", data, "basemap", "add", str(dem), "--dem", "--name", "Gale DEM")
    rovermap("--data", data, "traverse", "add", str(waypoint))
    rovermap("--data", data, "places", "add", str(targets))
    out = tmp_path / "gale.gpkg"
    rovermap("--data", data, "export", "--format", "gpkg", "-o", str(out))

    p = Project(data, create=False)
    xy = p.traverse().xy[0]
    # PROVENANCE.md: the DEM at the sol-1051 rover position is -4446.82 m.
    elev = query_layers(p, float(xy[0]), float(xy[1]))["elevation"]
    assert elev is not None and abs(elev["value"] - -4446.82) < 0.01
    lon, lat = p.site.to_lonlat(xy[0], xy[1])
    assert abs(lon - 137.37024) < 1e-6 and abs(lat - -4.667984) < 1e-6
    assert len(p.places()) == 3

    info = pyogrio.read_info(out, layer="traverse")
    assert "49900" in info["crs"], info["crs"]  # the Mars sphere, not WGS 84
    csv = tmp_path / "gale.csv"
    rovermap("--data", data, "export", "--format", "csv", "-o", str(csv))
    header, row = csv.read_text().splitlines()[:2]
    rec = dict(zip(header.split(","), row.split(","), strict=True))
    np.testing.assert_allclose([float(rec["lon"]), float(rec["lat"])], [137.37024, -4.667984],
                               atol=1e-6)
