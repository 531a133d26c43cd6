"""Export every format, read it back with GDAL/OGR (pyogrio) and check coordinates, CRS and
attributes against the site frame."""

from __future__ import annotations

import csv
import json
import shutil
import sqlite3
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pyogrio
import pyogrio.raw
import pyproj
import pytest
import shapely
from click.testing import CliRunner

from rovermap.body import MARS, SiteFrame
from rovermap.cli import main
from rovermap.errors import InputError, InputNotFoundError, NotFoundError
from rovermap.export import (
    FORMATS,
    _corrected,
    export_bytes,
    export_traverse,
    write_atomic,
)
from rovermap.project import Project

KML = "{http://www.opengis.net/kml/2.2}"
LOCATIONS = [0, 3, 5, 8]


def _assert_mars(crs_text: str) -> None:
    crs = pyproj.CRS.from_user_input(crs_text)
    assert crs.is_geographic
    assert crs.ellipsoid.semi_major_metre == MARS.radius_m
    assert crs.ellipsoid.semi_minor_metre == MARS.radius_m
    assert not crs.equals(pyproj.CRS("EPSG:4326"))
    assert crs.equals(MARS.crs, ignore_axis_order=True)


def _check_lonlat(site: SiteFrame, lon, lat, xy: np.ndarray) -> None:
    """Exported lon/lat equal the site frame's to < 1e-9 deg and map back to the positions."""
    elon, elat = site.to_lonlat(xy[:, 0], xy[:, 1])
    np.testing.assert_allclose(lon, elon, rtol=0, atol=1e-9)
    np.testing.assert_allclose(lat, elat, rtol=0, atol=1e-9)
    x, y = site.from_lonlat(np.asarray(lon), np.asarray(lat))
    np.testing.assert_allclose(np.column_stack([x, y]), xy, rtol=0, atol=1e-4)


def _points(geoms) -> np.ndarray:
    g = shapely.from_wkb(geoms)
    return shapely.get_coordinates(g)


def test_kml(project: Project, corrected, tmp_path: Path) -> None:
    pos, anchors = corrected
    out = export_traverse(project, tmp_path / "t.kml", "kml", positions=pos, anchors=anchors)
    root = ET.parse(out).getroot()
    assert root.tag == f"{KML}kml"
    assert root.get("hint") == "target=mars"
    site = project.require_site()
    line = root.find(f".//{KML}LineString/{KML}coordinates").text.split()
    ll = np.array([[float(v) for v in c.split(",")] for c in line])
    assert ll.shape == (9, 2)
    _check_lonlat(site, ll[:, 0], ll[:, 1], pos)
    styles = {s.get("id") for s in root.iter(f"{KML}Style")}
    assert {"traverse", "location", "location-corrected"} <= styles
    assert root.find(f".//{KML}Style[@id='traverse']/{KML}LineStyle/{KML}color").text \
        .lower().endswith("f0f0f0")
    pms = [pm for pm in root.iter(f"{KML}Placemark") if pm.find(f"{KML}Point") is not None]
    assert len(pms) == len(LOCATIONS)
    for pm, i in zip(pms, LOCATIONS, strict=True):
        data = {d.get("name"): d.find(f"{KML}value").text
                for d in pm.iter(f"{KML}Data")}
        assert int(data["idx"]) == i and int(data["pairs"]) >= 3
        assert data["corrected"] == ("true" if i in anchors else "false")
        assert pm.find(f"{KML}styleUrl").text == (
            "#location-corrected" if i in anchors else "#location")
        lon, lat = (float(v) for v in pm.find(f".//{KML}Point/{KML}coordinates").text.split(","))
        _check_lonlat(site, [lon], [lat], pos[[i]])

    # GDAL reads it back: one layer per folder, points with the ExtendedData fields.
    layers = [str(n) for n, _ in pyogrio.list_layers(out)]
    assert layers == ["Traverse", "Navcam locations"]
    meta, _, geoms, fields = pyogrio.raw.read(out, layer="Navcam locations")
    cols = list(meta["fields"])
    xy = _points(geoms)
    _check_lonlat(site, xy[:, 0], xy[:, 1], pos[LOCATIONS])
    assert [int(v) for v in fields[cols.index("sol")]] == [10, 11, 12, 13]
    assert [int(v) for v in fields[cols.index("drive")]] == [0, 88, 30, 14]
    assert [str(v) for v in fields[cols.index("corrected")]] == ["false", "true", "false",
                                                                  "true"]


def test_gpkg(project: Project, corrected, tmp_path: Path) -> None:
    pos, anchors = corrected
    out = export_traverse(project, tmp_path / "t.gpkg", "gpkg", positions=pos, anchors=anchors)
    site = project.require_site()
    layers = {str(n): str(g) for n, g in pyogrio.list_layers(out)}
    assert layers == {"traverse": "LineString", "locations": "Point"}
    for name in layers:
        _assert_mars(pyogrio.read_info(out, layer=name)["crs"])
    with sqlite3.connect(out) as db:
        srs = db.execute(
            "SELECT s.organization, s.organization_coordsys_id, s.definition "
            "FROM gpkg_geometry_columns g JOIN gpkg_spatial_ref_sys s USING (srs_id)").fetchall()
    db.close()
    assert len(srs) == 2
    for org, code, wkt in srs:
        assert (org, code) == ("IAU_2015", 49900)
        _assert_mars(wkt)

    _, _, geoms, fields = pyogrio.raw.read(out, layer="traverse")
    (line,) = shapely.from_wkb(geoms)
    ll = shapely.get_coordinates(line)
    _check_lonlat(site, ll[:, 0], ll[:, 1], pos)
    assert list(fields[1]) == ["corrected"] and list(fields[2]) == [9]

    meta, _, geoms, fields = pyogrio.raw.read(out, layer="locations")
    cols = list(meta["fields"])
    xy = _points(geoms)
    _check_lonlat(site, xy[:, 0], xy[:, 1], pos[LOCATIONS])
    col = lambda n: list(fields[cols.index(n)])  # noqa: E731
    assert col("idx") == LOCATIONS
    assert col("pairs") == [4, 5, 3, 6]
    assert col("site") == [3, 3, 4, 5]
    assert col("corrected") == [False, True, False, True]
    np.testing.assert_allclose(np.column_stack([col("x"), col("y")]), pos[LOCATIONS], atol=0)


def test_geojson(project: Project, corrected, tmp_path: Path) -> None:
    pos, anchors = corrected
    out = export_traverse(project, tmp_path / "t.geojson", "geojson", positions=pos,
                          anchors=anchors)
    site = project.require_site()
    doc = json.loads(out.read_text())
    assert doc["crs"] == {"type": "name",
                          "properties": {"name": "urn:ogc:def:crs:IAU_2015::49900"}}
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds == ["traverse"] + ["location"] * 4
    # GDAL honours the crs member: Mars, not WGS 84.
    info = pyogrio.read_info(out)
    _assert_mars(info["crs"])
    meta, _, geoms, fields = pyogrio.raw.read(out)
    g = shapely.from_wkb(geoms)
    ll = shapely.get_coordinates(g[0])
    _check_lonlat(site, ll[:, 0], ll[:, 1], pos)
    xy = shapely.get_coordinates(g[1:])
    _check_lonlat(site, xy[:, 0], xy[:, 1], pos[LOCATIONS])
    cols = list(meta["fields"])
    assert list(fields[cols.index("corrected")][1:]) == [False, True, False, True]
    assert list(fields[cols.index("sol")][1:]) == [10, 11, 12, 13]


def test_csv(project: Project, corrected, tmp_path: Path) -> None:
    pos, anchors = corrected
    out = export_traverse(project, tmp_path / "t.csv", "csv", positions=pos, anchors=anchors)
    site = project.require_site()
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["idx", "sol", "site", "drive", "x", "y", "lon", "lat", "z", "pairs",
                             "corrected", "location"]
    assert [int(r["location"]) for r in rows] == [int(i in LOCATIONS) for i in range(9)]
    assert [int(r["idx"]) for r in rows] == list(range(9))
    assert [int(r["corrected"]) for r in rows] == [int(i in anchors) for i in range(9)]
    xy = np.array([[float(r["x"]), float(r["y"])] for r in rows])
    np.testing.assert_array_equal(xy, pos)
    _check_lonlat(site, [float(r["lon"]) for r in rows], [float(r["lat"]) for r in rows], pos)

    # GDAL's CSV driver builds points from the lon/lat columns.
    meta, _, geoms, fields = pyogrio.raw.read(
        out, X_POSSIBLE_NAMES="lon", Y_POSSIBLE_NAMES="lat", AUTODETECT_TYPE="YES")
    ll = _points(geoms)
    _check_lonlat(site, ll[:, 0], ll[:, 1], pos)
    assert list(fields[list(meta["fields"]).index("pairs")]) == [4, 0, 0, 5, 0, 3, 0, 0, 6]

    only = export_traverse(project, tmp_path / "l.csv", "csv", positions=pos, anchors=anchors,
                           locations_only=True)
    with open(only, newline="") as fh:
        assert [int(r["idx"]) for r in csv.DictReader(fh)] == LOCATIONS


def test_original_and_default_paths(project: Project, corrected, tmp_path: Path) -> None:
    pos, anchors = corrected
    reported = project.traverse().xy
    out = export_traverse(project, tmp_path / "o.csv", "csv", positions=pos, anchors=anchors,
                          original=True)
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    np.testing.assert_array_equal([[float(r["x"]), float(r["y"])] for r in rows], reported)
    # The flags still say which locations carry a correction.
    assert [int(r["corrected"]) for r in rows] == [int(i in anchors) for i in range(9)]

    # Without positions: the project's own corrections (none yet) -> the reported path.
    p, a = _corrected(project)
    np.testing.assert_array_equal(p, reported)
    assert a == {}
    out = export_traverse(project, tmp_path / "d.geojson", "geojson")
    doc = json.loads(out.read_text())
    ll = np.array(doc["features"][0]["geometry"]["coordinates"])
    _check_lonlat(project.require_site(), ll[:, 0], ll[:, 1], reported)
    assert not any(f["properties"].get("corrected") for f in doc["features"])


def test_corrections_log_is_exported(project: Project, tmp_path: Path) -> None:
    pytest.importorskip("rovermap.fabric", reason="fabric stretch not written yet")
    from rovermap import corrections

    corrections.append(project, "move", user="t", base_version=0, point=3, to=(25.0, 10.0))
    pos, anchors = _corrected(project)
    assert set(anchors) == {3}
    np.testing.assert_allclose(pos[3], (25.0, 10.0))
    out = export_traverse(project, tmp_path / "c.csv", "csv")
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert (float(rows[3]["x"]), float(rows[3]["y"])) == (25.0, 10.0)
    assert [int(r["corrected"]) for r in rows] == [int(i == 3) for i in range(9)]
    # Positions passed in (as the server does) without anchors: the flags come from the log.
    body, _, _ = export_bytes(project, "csv", positions=pos)
    rows = list(csv.DictReader(body.decode().splitlines()))
    assert [int(r["corrected"]) for r in rows] == [int(i == 3) for i in range(9)]


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_export_bytes(project: Project, corrected, fmt: str, tmp_path: Path) -> None:
    pos, anchors = corrected
    body, media, name = export_bytes(project, fmt, positions=pos, anchors=anchors)
    assert media == FORMATS[fmt].media_type
    assert name == f"Test_Crater-traverse-corrected{FORMATS[fmt].ext}"
    path = tmp_path / name
    path.write_bytes(body)
    layers = pyogrio.list_layers(path) if fmt != "csv" else [["t"]]
    assert len(layers) >= 1
    if fmt in ("kml", "geojson", "csv"):
        f = export_traverse(project, tmp_path / f"ref{FORMATS[fmt].ext}", fmt, positions=pos,
                            anchors=anchors)
        assert f.read_bytes() == body
    _, _, name = export_bytes(project, fmt, original=True, locations_only=True)
    assert name == f"Test_Crater-traverse-reported-locations{FORMATS[fmt].ext}"


def test_ogrinfo_reads_kml_and_gpkg(project: Project, corrected, tmp_path: Path) -> None:
    ogrinfo = shutil.which("ogrinfo")
    if ogrinfo is None:
        pytest.fail("ogrinfo (Debian gdal-bin) is not installed: `make test` installs it")
    pos, anchors = corrected
    kml = export_traverse(project, tmp_path / "t.kml", "kml", positions=pos, anchors=anchors)
    gpkg = export_traverse(project, tmp_path / "t.gpkg", "gpkg", positions=pos, anchors=anchors)
    r = subprocess.run([ogrinfo, "-ro", "-al", "-so", str(kml)], capture_output=True,
                       text=True, check=True, timeout=60)
    assert "Navcam locations" in r.stdout and "Feature Count: 4" in r.stdout
    r = subprocess.run([ogrinfo, "-ro", "-al", "-so", str(gpkg)], capture_output=True,
                       text=True, check=True, timeout=60)
    assert "Layer name: traverse" in r.stdout and "Layer name: locations" in r.stdout
    assert "Feature Count: 4" in r.stdout
    assert 'ELLIPSOID["Mars (2015) - Sphere",3396190,0' in r.stdout
    assert "WGS 84" not in r.stdout
    assert "Warning" not in r.stderr  # GeoPackage 1.2: readable without complaint by old GDAL
    r = subprocess.run([ogrinfo, "-ro", str(gpkg), "locations", "-fid", "2"],
                       capture_output=True, text=True, check=True, timeout=60)
    assert "corrected (Integer(Boolean)) = 1" in r.stdout


def test_bad_arguments(project: Project, corrected, tmp_path: Path) -> None:
    pos, _ = corrected
    with pytest.raises(InputError, match="unknown export format 'shp'"):
        export_traverse(project, tmp_path / "t.shp", "shp")
    with pytest.raises(InputError, match=r"shape \(9, 2\)"):
        export_traverse(project, tmp_path / "t.kml", "kml", positions=pos[:5])
    bad = pos.copy()
    bad[2, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        export_traverse(project, tmp_path / "t.kml", "kml", positions=bad)
    with pytest.raises(InputNotFoundError, match="does not exist"):
        export_traverse(project, tmp_path / "nope" / "t.kml", "kml")
    with pytest.raises(InputError, match="is a folder"):
        export_traverse(project, tmp_path, "kml")
    empty = Project(tmp_path / "empty")
    with pytest.raises(NotFoundError, match="no frame"):
        export_traverse(empty, tmp_path / "e.kml", "kml")
    empty.set_site(project.require_site())
    with pytest.raises(NotFoundError, match="no traverse"):
        export_bytes(empty, "kml")
    empty.close()


def test_written_atomically(tmp_path: Path) -> None:
    target = tmp_path / "keep.kml"
    target.write_text("old")

    def half_then_fail(tmp: Path) -> None:
        tmp.write_text("half")
        raise InputError("writer failed")

    with pytest.raises(InputError, match="writer failed"):
        write_atomic(target, half_then_fail)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.kml"]


def test_cli(project: Project, tmp_path: Path) -> None:
    runner = CliRunner()
    data = ["--data", str(project.root)]
    for fmt in FORMATS:
        out = tmp_path / f"cli{FORMATS[fmt].ext}"
        r = runner.invoke(main, [*data, "export", "--format", fmt, "-o", str(out)])
        assert r.exit_code == 0, r.output
        assert out.stat().st_size > 0
    r = runner.invoke(main, [*data, "export", "-o", str(tmp_path / "auto.geojson"), "--original"])
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "auto.geojson").read_text())["rovermap"]["path"] == "reported"
    r = runner.invoke(main, [*data, "export", "-f", "csv", "--locations-only", "-o", "-"])
    assert r.exit_code == 0
    assert len(r.stdout.strip().splitlines()) == 1 + len(LOCATIONS)
    r = runner.invoke(main, [*data, "export", "-o", str(tmp_path / "x.txt")])
    assert r.exit_code == 1 and "cannot tell the export format" in r.output
    r = runner.invoke(main, [*data, "export", "--format", "shp"])
    assert r.exit_code == 2 and "shp" in r.output
    r = runner.invoke(main, ["--data", str(tmp_path / "none"), "export", "-f", "kml"])
    assert r.exit_code == 1 and "no rovermap project" in r.output
    assert not (tmp_path / "none").exists()
