"""Real data end to end through the CLI (issue 10 item 7): Spirit's Analyst's Notebook table and
shapefile, Perseverance's waypoints and the Gale DEM: import, see locations, adopt the
reference, export, read back with OGR, drive lengths checked against the rover's odometry."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pyogrio
import pyproj
import pytest
from click.testing import CliRunner

from rovermap.cli import main
from rovermap.project import Project
from tests.conftest import realdata

GEOD = pyproj.Geod(a=3396190.0, b=3396190.0)
SPIRIT = "traverse/mer2_spirit"


class Result:
    """What a CLI run gave: exit code, stdout, stderr."""

    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def rovermap(*args: str, ok: bool = True) -> Result:
    """Run the real CLI in this process (click's runner: the commands a user types, without
    a Python start-up per command)."""
    r = CliRunner().invoke(main, list(args), catch_exceptions=False)
    out = Result(r.exit_code, r.stdout, r.stderr)
    if ok:
        assert out.returncode == 0, out.stdout + out.stderr
    return out


@pytest.mark.slow
def test_spirit_csv_locations_reference_and_true_drive_lengths(tmp_path: Path) -> None:
    table = realdata(f"{SPIRIT}/MERA-MER2-Spirit_traverse_path.csv")
    data = str(tmp_path / "spirit")
    out = rovermap("--data", data, "traverse", "add", str(table)).stdout
    assert "8804 points" in out and "8528 locations" in out
    assert "8804 with reference corrected positions" in out
    r = rovermap("--data", data, "traverse", "adopt-reference", "--sites", "--user", "h3")
    assert "moved 140 of 140 locations" in r.stdout
    p = Project(data, create=False)
    from rovermap import corrections

    assert len(corrections.state(p).anchors) == 140
    trav = p.traverse()
    assert trav is not None and trav.corrected_xy is not None

    # every format writes; the GeoPackage holds the path, the reference and the locations
    gpkg = tmp_path / "spirit.gpkg"
    rovermap("--data", data, "export", "-o", str(gpkg), "--with-reference")
    layers = [name for name, _ in pyogrio.list_layers(gpkg)]
    assert layers == ["traverse", "reference", "locations"]
    meta, _, _, fields = pyogrio.raw.read(gpkg, layer="locations")
    names = list(meta["fields"])
    assert len(fields[0]) == 8528 and {"sol", "site", "drive", "z", "end_sol"} <= set(names)
    corrected = fields[names.index("corrected")]
    assert int(np.asarray(corrected).sum()) == 140
    rovermap("--data", data, "export", "-o", str(tmp_path / "s.kml"), "--reference")

    # the reported path keeps the rover's own drive lengths on Mars' sphere to 0.1 %
    rep = tmp_path / "reported.csv"
    rovermap("--data", data, "export", "-o", str(rep), "--original")
    with open(rep, newline="") as fh:
        rows = list(csv.DictReader(fh))
    lon = np.array([float(r["lon"]) for r in rows])
    lat = np.array([float(r["lat"]) for r in rows])
    ground = GEOD.inv(lon[:-1], lat[:-1], lon[1:], lat[1:])[2]
    raw = np.genfromtxt(table, delimiter=",", names=True)
    order = np.lexsort((np.arange(len(raw)), raw["START_SOL"], raw["DRIVE"], raw["SITE"]))
    steps = np.hypot(np.diff(raw["RAW_X"][order]), np.diff(raw["RAW_Y"][order]))
    k = steps > 1.0
    ratio = ground[k] / steps[k]
    assert k.sum() > 700 and np.abs(np.median(ratio) - 1) < 1e-3
    assert np.abs(ratio - 1).max() < 1e-3


def test_spirit_shapefile_geometry_disagrees_with_columns(tmp_path: Path) -> None:
    shp = realdata(f"{SPIRIT}/MERA_TRAVERSE.shp")
    r = rovermap("--data", str(tmp_path / "a"), "traverse", "add", str(shp))
    assert "disagree by 445 m" in r.stderr and "used the columns" in r.stderr
    assert "8475 locations" in r.stdout
    g = rovermap("--data", str(tmp_path / "b"), "traverse", "add", str(shp), "--use-geometry")
    assert "used the geometry (asked for)" in g.stderr
    a = Project(tmp_path / "a", create=False)
    b = Project(tmp_path / "b", create=False)
    assert a.site is not None and b.site is not None
    d = GEOD.inv(a.site.lon0, a.site.lat0, b.site.lon0, b.site.lat0)[2]
    assert 400 < d < 500  # the geometry starts ~440 m from the LON/LAT columns


def test_perseverance_attributes_survive_export(tmp_path: Path) -> None:
    m20 = realdata("traverse/m2020_perseverance/M20_waypoints_sol1110_all.json")
    data = str(tmp_path / "m20")
    assert "380 locations" in rovermap("--data", data, "traverse", "add", str(m20)).stdout
    out = tmp_path / "m20.csv"
    rovermap("--data", data, "export", "-o", str(out))
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 380 and all(r["location"] == "1" for r in rows)
    assert {"Note", "RMC", "dist_total_m", "z"} <= set(rows[0])
    assert rows[-1]["sol"] == "1110" and rows[-1]["site"] == "51"
    assert float(rows[0]["z"]) == -2569.91
    # GeoPackage: the same attributes, typed
    gpkg = tmp_path / "m20.gpkg"
    rovermap("--data", data, "export", "-o", str(gpkg))
    meta, _, _, fields = pyogrio.raw.read(gpkg, layer="locations")
    names = list(meta["fields"])
    assert "Note" in names and float(fields[names.index("dist_total_m")][-1]) > 25000


def test_gale_z_from_dem_and_empty_unknowns(tmp_path: Path) -> None:
    mission = "orbital/msl_gale_mmgis_test_mission"
    dem = realdata(f"{mission}/Data/missionDEM.tif")
    data = str(tmp_path / "gale")
    rovermap("--data", data, "basemap", "add", str(dem), "--dem", "--name", "Gale DEM",
             "--no-progress")
    # the sol-1051 rover position with no height, sol, site or drive
    pts = tmp_path / "p.csv"
    pts.write_text("lon,lat\n137.37024,-4.667984\n137.3703,-4.66799\n")
    rovermap("--data", data, "traverse", "add", str(pts))
    out = tmp_path / "g.csv"
    rovermap("--data", data, "export", "-o", str(out))
    with open(out, newline="") as fh:
        row = next(csv.DictReader(fh))
    assert row["sol"] == row["site"] == row["drive"] == row["z"] == ""  # empty, not -1
    rovermap("--data", data, "export", "-o", str(out), "--z-from-dem", "--overwrite")
    with open(out, newline="") as fh:
        row = next(csv.DictReader(fh))
    # PROVENANCE.md: the DEM at the sol-1051 rover position is -4446.82 m
    assert abs(float(row["z"]) - -4446.82) < 0.05
    # places as a layer / folder of their own: all 3 ChemCam targets
    rovermap("--data", data, "places", "add", str(realdata(f"{mission}/Layers/ChemCam/"
                                                         "chemcam.json")))
    gpkg = tmp_path / "g.gpkg"
    rovermap("--data", data, "export", "-o", str(gpkg), "--with-places")
    assert [name for name, _ in pyogrio.list_layers(gpkg)] == ["traverse", "locations",
                                                               "places"]
    meta, _, _, fields = pyogrio.raw.read(gpkg, layer="places")
    assert sorted(fields[list(meta["fields"]).index("name")]) == [
        "Buckskin", "Hewolf", "Sorrel_Springs"]
    kml = tmp_path / "g.kml"
    rovermap("--data", data, "export", "-o", str(kml), "--with-places")
    assert "<name>Places</name>" in kml.read_text()


def test_earth_crs_refused_unless_crs_says_otherwise(tmp_path: Path) -> None:
    drives = realdata(f"{SPIRIT}/drives.geojson")  # labelled EPSG:4326, really Mars degrees
    # a GeoJSON naming EPSG:4326 is the format's default: read as Mars lon/lat
    assert rovermap("--data", str(tmp_path / "d"), "traverse", "add", str(drives)).returncode == 0
    # a GeoPackage stating WGS 84 is refused, naming the file, and --crs overrides it
    gpkg = tmp_path / "wgs84.gpkg"
    import shapely

    pyogrio.raw.write(gpkg, np.array([shapely.to_wkb(shapely.Point(175.47, -14.57))],
                                     dtype=object), [], [], geometry_type="Point",
                      crs="EPSG:4326", driver="GPKG")
    bad = rovermap("--data", str(tmp_path / "e"), "traverse", "add", str(gpkg), ok=False)
    assert bad.returncode != 0 and "wgs84.gpkg: CRS 'WGS 84'" in bad.stdout + bad.stderr
    assert "pass --crs IAU_2015:49900" in bad.stdout + bad.stderr
    assert not (tmp_path / "e").exists()  # a failed first import leaves no project behind
    rovermap("--data", str(tmp_path / "e"), "traverse", "add", str(gpkg), "--crs",
             "IAU_2015:49900")
