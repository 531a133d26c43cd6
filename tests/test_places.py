"""Place names and location metadata: GeoJSON/CSV/GDAL readers, CRS handling, bad input, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyogrio.raw
import pytest
import shapely
from click.testing import CliRunner

from rovermap.body import SiteFrame
from rovermap.cli import main
from rovermap.errors import InputError, InputNotFoundError
from rovermap.export import export_traverse
from rovermap.models import Traverse
from rovermap.places import read_location_meta, read_places
from rovermap.project import Project
from tests.conftest import REALDATA, realdata

REAL = REALDATA / "orbital/msl_gale_mmgis_test_mission"
CHEMCAM = REAL / "Layers/ChemCam/chemcam.json"
EQC0 = "IAU_2015:49910"  # Mars 2000/2015 sphere, equirectangular, clon 0 (MMGIS easting/northing)


@pytest.fixture
def site() -> SiteFrame:
    return SiteFrame.from_reference(-4.668, 137.3703)


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _fc(features: list[dict], **extra) -> str:
    return json.dumps({"type": "FeatureCollection", **extra, "features": features})


def _pt(props: dict, coords: list) -> dict:
    return {"type": "Feature", "properties": props,
            "geometry": {"type": "Point", "coordinates": coords}}


# -- places: GeoJSON -------------------------------------------------------------------------
def test_geojson_lonlat(site: SiteFrame, tmp_path: Path) -> None:
    f = _write(tmp_path / "p.geojson", _fc([
        _pt({"name": "Rock A", "kind": "target", "note": "bright"}, [137.3705, -4.6681]),
        _pt({"Name": "Ridge"}, [137.37, -4.6675, -4440.5]),
    ]))
    a, b = read_places(f, site)
    x, y = site.from_lonlat([137.3705, 137.37], [-4.6681, -4.6675])
    np.testing.assert_allclose([[a.x, a.y], [b.x, b.y]], np.column_stack([x, y]), atol=1e-9)
    assert (a.name, a.kind, a.props) == ("Rock A", "target", {"note": "bright"})
    assert (b.name, b.kind, b.props) == ("Ridge", "feature", {"z": -4440.5})


def test_geojson_crs_member_and_option(site: SiteFrame, tmp_path: Path) -> None:
    e, n = 8142584.91183, -276694.108957
    proj = _fc([_pt({"label": "P"}, [e, n])],
               crs={"type": "name", "properties": {"name": "urn:ogc:def:crs:IAU_2015::49910"}})
    (p,) = read_places(_write(tmp_path / "a.geojson", proj), site)
    np.testing.assert_allclose([p.x, p.y], site.from_projected(e, n, EQC0), atol=1e-9)
    # The same numbers with the CRS given explicitly.
    (q,) = read_places(_write(tmp_path / "b.json", _fc([_pt({"label": "P"}, [e, n])])), site,
                       crs=EQC0)
    assert (q.x, q.y) == (p.x, p.y)
    # A file labelled CRS84 (as RFC 7946 tools label everything) is read as plain lon/lat.
    crs84 = _fc([_pt({"name": "Q"}, [137.37, -4.668])],
                crs={"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}})
    (r,) = read_places(_write(tmp_path / "c.geojson", crs84), site)
    np.testing.assert_allclose([r.x, r.y], site.from_lonlat(137.37, -4.668), atol=1e-9)
    # ...but WGS 84 asked for explicitly is refused: it is not on Mars.
    with pytest.raises(InputError, match=r"c\.geojson: CRS 'WGS 84' \(--crs\) is an Earth CRS "
                                         r"\(radius 6378137 m\), not on Mars"):
        read_places(tmp_path / "c.geojson", site, crs="EPSG:4326")


def test_exported_locations_read_back_as_places(tmp_path: Path) -> None:
    project = Project(tmp_path / "site")
    site = SiteFrame.from_reference(-1.95, 354.47)
    project.set_site(site)
    xy = np.array([[0, 0], [12.5, 3.25], [30, -7]])
    project.set_traverse(Traverse.from_xy(xy, sol=[1, 2, 3], pairs=[3, 0, 4]))
    for ext in ("geojson", "gpkg", "kml"):
        out = export_traverse(project, tmp_path / f"t.{ext}", ext, locations_only=True)
        got = read_places(out, site, kind="location")
        assert [p.name for p in got] == ["Sol 1", "Sol 3"]
        np.testing.assert_allclose([[p.x, p.y] for p in got], xy[[0, 2]], atol=1e-4)
    project.close()


# -- places: CSV -----------------------------------------------------------------------------
def test_csv_site_metres_lonlat_and_projected(site: SiteFrame, tmp_path: Path) -> None:
    f = _write(tmp_path / "xy.csv", "name,kind,x,y,sol,comment\nA,target,1.5,-2,1053,nice\n"
                                    "B,,10,20,,\n")
    a, b = read_places(f, site, kind="feature")
    assert (a.name, a.kind, a.x, a.y, a.props) == ("A", "target", 1.5, -2.0,
                                                   {"sol": 1053, "comment": "nice"})
    assert (b.name, b.kind, b.x, b.y, b.props) == ("B", "feature", 10.0, 20.0, {})

    f = _write(tmp_path / "ll.csv", "Target;Longitude;Latitude\nC;137.371;-4.669\n")
    (c,) = read_places(f, site)
    np.testing.assert_allclose([c.x, c.y], site.from_lonlat(137.371, -4.669), atol=1e-9)

    f = _write(tmp_path / "en.csv", "name\teasting_m\tnorthing_m\nD\t8142584.9\t-276694.1\n")
    (d,) = read_places(f, site, crs=EQC0)
    np.testing.assert_allclose([d.x, d.y], site.from_projected(8142584.9, -276694.1, EQC0),
                               atol=1e-9)
    # Without --crs, easting/northing are in the site's own projection.
    (d0,) = read_places(f, site)
    np.testing.assert_allclose([d0.x, d0.y], site.from_projected(8142584.9, -276694.1),
                               atol=1e-9)


def test_real_chemcam_targets(site: SiteFrame, tmp_path: Path) -> None:
    realdata(CHEMCAM)
    got = read_places(CHEMCAM, site, kind="target")
    assert [p.name for p in got] == ["Sorrel_Springs", "Buckskin", "Hewolf"]
    assert {p.kind for p in got} == {"target"}
    # The geometry is lon/lat; the attributes carry the same points as easting/northing in
    # Mars equirectangular clon 0, to 1e-6 m: both must land on the same site metres.
    e = [p.props["easting_m"] for p in got]
    n = [p.props["northing_m"] for p in got]
    x, y = site.from_projected(e, n, EQC0)
    np.testing.assert_allclose([[p.x, p.y] for p in got], np.column_stack([x, y]), atol=1e-4)
    # The targets sit within a few metres of each other (one ChemCam workspace).
    xy = np.array([[p.x, p.y] for p in got])
    assert np.ptp(xy, axis=0).max() < 5
    # The same targets as a CSV of easting/northing with --crs.
    rows = ["TARGET,SITE,DRIVE,easting_m,northing_m"] + [
        f"{p.name},{p.props['SITE']:.0f},{p.props['DRIVE']:.0f},{p.props['easting_m']!r},"
        f"{p.props['northing_m']!r}" for p in got]
    csv_got = read_places(_write(tmp_path / "cc.csv", "\n".join(rows) + "\n"), site, crs=EQC0)
    np.testing.assert_allclose([[p.x, p.y] for p in csv_got], np.column_stack([x, y]),
                               atol=1e-9)
    assert csv_got[0].props == {"SITE": 48, "DRIVE": 2470}
    # And as location metadata: three ChemCam observations at site 48, drive 2470.
    meta = read_location_meta(CHEMCAM, kind="chemcam")
    assert [(s, d, k) for s, d, k, _ in meta] == [(48, 2470, "chemcam")] * 3
    assert meta[0][3]["TARGET"] == "Sorrel_Springs"
    assert meta[0][3]["geometry"]["type"] == "Point"


def test_gdal_vector_places(site: SiteFrame, tmp_path: Path) -> None:
    f = tmp_path / "p.gpkg"
    e, n = np.array([8142584.9, 8142590.0]), np.array([-276694.1, -276690.0])
    pyogrio.raw.write(f, shapely.to_wkb(shapely.points(np.column_stack([e, n]))),
                      [np.array(["A", "B"], dtype=object), np.array([1.5, np.nan])],
                      fields=["name", "depth"], crs=EQC0, geometry_type="Point", driver="GPKG")
    a, b = read_places(f, site)
    x, y = site.from_projected(e, n, EQC0)
    np.testing.assert_allclose([[a.x, a.y], [b.x, b.y]], np.column_stack([x, y]), atol=1e-9)
    assert a.props == {"depth": 1.5} and b.props == {}


# -- places: bad input -----------------------------------------------------------------------
@pytest.mark.parametrize(("name", "text", "message"), [
    ("a.csv", "label,x,y\nA,1,2\n,3,4\n", r"a\.csv: line 3: the name \('label'\) is empty"),
    ("b.csv", "x,y\n1,2\n", r"b\.csv: line 2: no name \(expected one of"),
    ("c.csv", "name,x,y\nA,1,2\nB,abc,4\n", r"c\.csv: line 3 \('B'\): column 'x' is 'abc', "
                                            "not a number"),
    ("d.csv", "name,lon,lat\nA,137,nan\n", r"d\.csv: line 2 \('A'\): column 'lat' is 'nan'"),
    ("e.csv", "name,foo,bar\nA,1,2\n", r"e\.csv: no coordinate columns"),
    ("f.csv", "name,lon,lat\nA,137,-4\nB,-4,137\n", r"f\.csv: line 3 \('B'\): latitude 137"),
    ("g.csv", "", r"g\.csv: the file is empty"),
    ("h.csv", "name,x,y\n", r"h\.csv: no data rows"),
    ("i.xyz", "name x y", r"i\.xyz: unknown format '\.xyz'"),
    ("j.geojson", '{"type": "FeatureCollection", "features": [', r"j\.geojson: malformed JSON "
                                                                 "at line 1 column"),
    ("k.geojson", _fc([_pt({"name": "A"}, [1, 2]),
                       {"type": "Feature", "properties": {"name": "L"},
                        "geometry": {"type": "LineString", "coordinates": [[1, 2], [3, 4]]}}]),
     r"k\.geojson: feature 2 \('L'\): geometry is LineString, not a Point"),
    ("l.geojson", '{"type": "FeatureCollection", "features": [{"type": "Feature", '
                  '"properties": {"name": "N"}, "geometry": {"type": "Point", '
                  '"coordinates": [NaN, 2]}}]}',
     r"l\.geojson: feature 1 \('N'\): the first coordinate is nan"),
    ("m.geojson", _fc([_pt({"title": "T", "v": "x"}, ["a", 2])]),
     r"m\.geojson: feature 1 \('T'\): the first coordinate is 'a', not a number"),
    ("n.json", json.dumps([1, 2]), r"n\.json: not a GeoJSON FeatureCollection"),
    ("o.geojson", _fc([_pt({"id": 3}, [1, 2])]), r"o\.geojson: feature 1: no name"),
])
def test_bad_places(site: SiteFrame, tmp_path: Path, name: str, text: str, message: str) -> None:
    f = _write(tmp_path / name, text)
    with pytest.raises(InputError, match=message):
        read_places(f, site)


def test_missing_and_bad_crs(site: SiteFrame, tmp_path: Path) -> None:
    with pytest.raises(InputNotFoundError, match=r"nope\.csv: no such file"):
        read_places(tmp_path / "nope.csv", site)
    f = _write(tmp_path / "p.csv", "name,x,y\nA,1,2\n")
    with pytest.raises(InputError, match=r"p\.csv: unknown CRS 'MARS:123'"):
        read_places(f, site, crs="MARS:123")
    with pytest.raises(InputError, match=r"p\.csv: no coordinate columns \(expected lon/lat"):
        read_places(f, site, crs="IAU_2015:49900")


# -- location metadata -----------------------------------------------------------------------
def test_location_meta_json_and_csv(tmp_path: Path) -> None:
    f = _write(tmp_path / "obs.json", json.dumps([
        {"site": 48, "drive": 2470, "kind": "chemcam", "target": "Buckskin", "shots": [30, 30]},
        {"SITE": 48.0, "Drive": "2470", "product": "NLB_1"},
    ]))
    got = read_location_meta(f, kind="navcam")
    assert got == [(48, 2470, "chemcam", {"target": "Buckskin", "shots": [30, 30]}),
                   (48, 2470, "navcam", {"product": "NLB_1"})]
    f = _write(tmp_path / "plan.csv", "site,drive,activity,duration_s\n3,88,drive to rock,1200\n"
                                      "3,88,arm,\n")
    assert read_location_meta(f, kind="plan") == [
        (3, 88, "plan", {"activity": "drive to rock", "duration_s": 1200}),
        (3, 88, "plan", {"activity": "arm"})]


@pytest.mark.parametrize(("name", "text", "kind", "message"), [
    ("a.csv", "site,kind\n1,plan\n", None, r"a\.csv: line 2: no drive field"),
    ("b.csv", "drive,kind\n1,plan\n", None, r"b\.csv: line 2: no site field"),
    ("c.csv", "site,drive\n1,2\n", None, r"c\.csv: line 2: no kind \(add a 'kind' field or "
                                        "pass --kind\\)"),
    ("d.csv", "site,drive,kind\n1,2,plan\n1.5,3,plan\n", None,
     r"d\.csv: line 3: site is 1\.5, not an integer"),
    ("e.csv", "site,drive,kind\n1,x,plan\n", None, r"e\.csv: line 2: drive is 'x', not an "
                                                   "integer"),
    ("f.json", '[{"site": 1, "drive": 2, "v": NaN}]', "k", r"f\.json: item 1: field 'v' is nan"),
    ("g.json", '[{"site": 1, "drive": 2}, "oops"]', "k", r"g\.json: item 2: expected an object"),
    ("h.json", '[{"site": 1, "drive": 2,}]', "k", r"h\.json: malformed JSON at line 1"),
    ("i.json", '{"what": 1}', "k", r"i\.json: expected a JSON list of objects"),
    ("j.json", '[{"site": -1, "drive": 2}]', "k", r"j\.json: item 1: site is -1; it must be 0"),
    ("k.json", "[]", "k", r"k\.json: no records"),
    ("l.geojson", '[{"site": 1, "drive": 2, "m": {"a": [1, Infinity]}}]', "k",
     r"l\.geojson: item 1: field 'm\.a\[1\]' is inf"),
    ("m.gpkg", "x", "k", r"m\.gpkg: location metadata must be JSON or CSV"),
])
def test_bad_location_meta(tmp_path: Path, name: str, text: str, kind: str | None,
                           message: str) -> None:
    f = _write(tmp_path / name, text)
    with pytest.raises(InputError, match=message):
        read_location_meta(f, kind=kind)


# -- CLI: one transaction, nothing stored on bad input ---------------------------------------
def test_cli_places_and_observations(tmp_path: Path) -> None:
    project = Project(tmp_path / "site")
    site = SiteFrame.from_reference(-4.668, 137.3703)
    project.set_site(site)
    project.set_traverse(Traverse.from_xy([[0, 0], [5, 5]], site=[48, 48], drive=[2400, 2470],
                                          pairs=[3, 4]))
    data = ["--data", str(project.root)]
    runner = CliRunner()

    bad = _write(tmp_path / "bad.csv", "name,lon,lat\nA,137.37,-4.668\nB,137.37,oops\n")
    r = runner.invoke(main, [*data, "places", "add", str(bad)])
    assert r.exit_code == 1
    assert "bad.csv: line 3 ('B'): column 'lat' is 'oops', not a number" in r.output
    assert project.places() == []

    good = _write(tmp_path / "good.csv", "name,lon,lat\nA,137.37,-4.668\nB,137.371,-4.669\n")
    r = runner.invoke(main, [*data, "places", "add", str(good), "--kind", "target"])
    assert r.exit_code == 0, r.output
    assert "added 2 places" in r.output
    assert [(p.name, p.kind) for p in project.places()] == [("A", "target"), ("B", "target")]
    r = runner.invoke(main, [*data, "places", "list", "--json"])
    rows = json.loads(r.stdout)  # one JSON array (the --json convention of every listing)
    assert [row["name"] for row in rows] == ["A", "B"]
    assert abs(rows[1]["lon"] - 137.371) < 1e-9 and abs(rows[1]["lat"] + 4.669) < 1e-9
    r = runner.invoke(main, [*data, "places", "list"])
    assert r.exit_code == 0 and "target" in r.stdout

    badm = _write(tmp_path / "obs.csv", "site,drive,kind\n48,2470,chemcam\n48,,chemcam\n")
    r = runner.invoke(main, [*data, "observations", "add", str(badm)])
    assert r.exit_code == 1 and "obs.csv: line 3: no drive field" in r.output
    assert project.location_meta(48, 2470) == []
    okm = _write(tmp_path / "obs.json", json.dumps(
        [{"site": 48, "drive": 2470, "target": "Buckskin"}, {"site": 9, "drive": 1}]))
    r = runner.invoke(main, [*data, "observations", "add", str(okm), "--kind", "chemcam"])
    assert r.exit_code == 0, r.output
    assert "added 2 records" in r.output and "1 of them match no traverse point" in r.output
    assert project.location_meta(48, 2470) == [{"kind": "chemcam",
                                                "data": {"target": "Buckskin"}}]
    r = runner.invoke(main, [*data, "observations", "list", "48", "2470"])
    assert json.loads(r.stdout) == {"kind": "chemcam", "data": {"target": "Buckskin"}}
    project.close()


def test_one_crs_policy_for_places(site: SiteFrame, tmp_path: Path) -> None:
    """A GeoPackage stating WGS 84 is refused like a traverse's (body.resolve_crs); --crs with
    the body's CRS reads its degrees as Mars lon/lat."""
    f = tmp_path / "wgs.gpkg"
    pyogrio.raw.write(f, shapely.to_wkb(shapely.points([[137.37, -4.668]])),
                      [np.array(["A"], dtype=object)], fields=["name"], crs="EPSG:4326",
                      geometry_type="Point", driver="GPKG")
    with pytest.raises(InputError, match=r"wgs\.gpkg: CRS 'WGS 84' \(the file's CRS\) is an "
                                         r"Earth CRS .* pass --crs IAU_2015:49900"):
        read_places(f, site)
    (p,) = read_places(f, site, crs="IAU_2015:49900")
    np.testing.assert_allclose([p.x, p.y], site.from_lonlat(137.37, -4.668), atol=1e-6)
