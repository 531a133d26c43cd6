"""Every traverse format round-trips small synthetic files; bad input names file and line."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from pyogrio.raw import write

from rovermap.body import SiteFrame
from rovermap.errors import InputError, InputNotFoundError
from rovermap.traverse import detect_format, read_traverse, read_traverse_with_site


def _check(t, pts, *, atol: float = 1e-6, z: bool = True, extras: bool = True) -> None:
    np.testing.assert_allclose(t.xy, pts["xy"], atol=atol)
    assert t.sol.tolist() == pts["sol"].tolist()
    assert t.site.tolist() == pts["site"].tolist()
    assert t.drive.tolist() == pts["drive"].tolist()
    if z:
        np.testing.assert_allclose(t.z, pts["z"], atol=1e-9)
    if extras:
        np.testing.assert_allclose(t.heading, pts["heading"], atol=1e-9)
        assert t.pairs.tolist() == pts["pairs"].tolist()


def _csv(path: Path, header: list[str], cols: list[np.ndarray], delim: str = ",") -> Path:
    lines = [delim.join(header)]
    for row in zip(*cols, strict=True):
        lines.append(delim.join(repr(float(v)) if isinstance(v, float | np.floating) else str(v)
                                for v in row))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_csv_site_metres(tmp_path: Path, site: SiteFrame, points: dict) -> None:
    p = points
    f = _csv(tmp_path / "t.csv", ["SOL", "Site", "drive", "X", "Y", "Z", "Heading", "Pairs"],
             [p["sol"], p["site"], p["drive"], p["xy"][:, 0], p["xy"][:, 1], p["z"],
              p["heading"], p["pairs"]])
    _check(read_traverse(f, site=site), p)


def test_csv_mer_convention(tmp_path: Path, site: SiteFrame, points: dict) -> None:
    p = points
    # MER site frame: +X north, +Y east, +Z down
    f = _csv(tmp_path / "t.csv", ["sol", "site", "drive", "x", "y", "z", "heading",
                                  "navcam_pairs"],
             [p["sol"], p["site"], p["drive"], p["xy"][:, 1], p["xy"][:, 0], -p["z"],
              p["heading"], p["pairs"]])
    _check(read_traverse(f, site=site, convention="mer"), p)


def test_csv_lonlat_and_tabs(tmp_path: Path, site: SiteFrame, points: dict) -> None:
    p = points
    f = _csv(tmp_path / "t.tsv", ["Sol", "Site", "Drive", "Longitude", "Latitude", "Z",
                                  "yaw", "stereo_pairs", "note"],
             [p["sol"], p["site"], p["drive"], p["lon"], p["lat"], p["z"], p["heading"],
              p["pairs"], ["a", "b", "c", "d", "e", "f"]], delim="\t")
    t = read_traverse(f, site=site)
    _check(t, p, atol=1e-5)
    assert t.props is not None and t.props[2] == {"note": "c"}


def test_csv_easting_northing_with_crs(tmp_path: Path, site: SiteFrame, points: dict) -> None:
    p = points
    e, n = site.to_projected(p["xy"][:, 0], p["xy"][:, 1])
    f = _csv(tmp_path / "t.csv", ["sol", "site", "drive", "Easting", "Northing", "elev",
                                  "heading", "pairs"],
             [p["sol"], p["site"], p["drive"], e, n, p["z"], p["heading"], p["pairs"]])
    _check(read_traverse(f, site=site), p)  # default: the site's own projection
    # the same numbers declared in another CRS
    other = "+proj=eqc +lon_0=175.5 +lat_ts=0 +R=3396190 +units=m +no_defs"
    t = read_traverse(f, site=site, crs=other)
    assert np.abs(t.xy - p["xy"]).max() > 1.0


def test_csv_decimal_comma(tmp_path: Path, site: SiteFrame) -> None:
    f = tmp_path / "t.tsv"
    f.write_text("SITE\tDRIVE\tX\tY\n1\t0\t0,5\t-1,25\n1\t2\t3\t4,5\n")
    np.testing.assert_allclose(read_traverse(f, site=site).xy, [[0.5, -1.25], [3.0, 4.5]])


def test_csv_iau_lonlat_crs_and_new_site(tmp_path: Path, points: dict) -> None:
    p = points
    f = _csv(tmp_path / "t.csv", ["sol", "x", "y"], [p["sol"], p["lon"], p["lat"]])
    t, s = read_traverse_with_site(f, site=None, crs="IAU_2015:49900")
    assert abs(s.lat0 - p["lat"][0]) < 1e-9 and abs(s.lon0 - p["lon"][0]) < 1e-9
    np.testing.assert_allclose(t.xy[0], [0, 0], atol=1e-6)
    d = np.hypot(*np.diff(t.xy, axis=0).T)
    np.testing.assert_allclose(d, np.hypot(*np.diff(p["xy"], axis=0).T), rtol=1e-3)


def _write_vector(path: Path, pts: dict, driver: str, *, line: bool = False,
                  crs: str = "EPSG:4326") -> Path:
    xyz = np.column_stack([pts["lon"], pts["lat"], pts["z"]])
    if line:
        geoms = [shapely.to_wkb(shapely.linestrings(xyz))]
        fields = [np.array([7], dtype="int32")]
        names = ["sol"]
        gtype = "LineString Z"
    else:
        geoms = list(shapely.to_wkb(shapely.points(xyz)))
        fields = [pts[k].astype("int32") for k in ("sol", "site", "drive", "pairs")] + \
            [pts["heading"].astype(float)]
        names = ["sol", "site", "drive", "pairs", "heading"]
        gtype = "Point Z"
    write(path, np.array(geoms, dtype=object), fields, names, geometry_type=gtype, crs=crs,
          driver=driver)
    return path


@pytest.mark.parametrize("ext, driver", [("geojson", "GeoJSON"), ("kml", "KML"),
                                         ("gpkg", "GPKG"), ("shp", "ESRI Shapefile")])
def test_vector_points_round_trip(tmp_path: Path, site: SiteFrame, points: dict, ext: str,
                                  driver: str) -> None:
    # GeoJSON and KML are lon/lat by definition; a shapefile or GeoPackage states its CRS
    crs = "EPSG:4326" if ext in ("geojson", "kml") else "IAU_2015:49900"
    f = _write_vector(tmp_path / f"t.{ext}", points, driver, crs=crs)
    t = read_traverse(f, site=site)
    _check(t, points, atol=1e-5, z=ext != "kml")  # KML altitude mode may drop z


@pytest.mark.parametrize("ext, driver", [("gpkg", "GPKG"), ("shp", "ESRI Shapefile")])
def test_earth_crs_is_an_error_unless_crs_says_otherwise(
        tmp_path: Path, site: SiteFrame, points: dict, ext: str, driver: str) -> None:
    f = _write_vector(tmp_path / f"t.{ext}", points, driver, crs="EPSG:4326")
    with pytest.raises(InputError, match=rf"t\.{ext}: CRS 'WGS 84' \(the file's CRS\) is an "
                       r"Earth CRS .* pass --crs IAU_2015:49900"):
        read_traverse(f, site=site)
    _check(read_traverse(f, site=site, crs="IAU_2015:49900"), points, atol=1e-5)
    with pytest.raises(InputError, match=r"CRS 'WGS 84' \(--crs\) is an Earth CRS"):
        read_traverse(f, site=site, crs="EPSG:4326")
    # a GeoJSON naming a CRS other than its default is taken at its word
    g = tmp_path / "utm.geojson"
    g.write_text(json.dumps({"type": "FeatureCollection", "crs": {
        "type": "name", "properties": {"name": "EPSG:32633"}}, "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "Point",
                                                          "coordinates": [1, 2]}}]}))
    with pytest.raises(InputError, match=r"utm\.geojson: CRS 'WGS 84 / UTM zone 33N'"):
        read_traverse(g, site=site)


@pytest.mark.parametrize("ext, driver", [("geojson", "GeoJSON"), ("gpkg", "GPKG")])
def test_vector_line_one_row_per_vertex(tmp_path: Path, site: SiteFrame, points: dict,
                                        ext: str, driver: str) -> None:
    f = _write_vector(tmp_path / f"l.{ext}", points, driver, line=True,
                      crs="EPSG:4326" if ext == "geojson" else "IAU_2015:49900")
    t = read_traverse(f, site=site)
    np.testing.assert_allclose(t.xy, points["xy"], atol=1e-5)
    assert (t.sol == 7).all()


def test_handwritten_kml_extended_data(tmp_path: Path, site: SiteFrame) -> None:
    lon, lat = site.to_lonlat(np.array([0.0, 10.0]), np.array([0.0, 5.0]))
    marks = "".join(
        f"<Placemark><name>p{i}</name><ExtendedData><Data name='Sol'><value>{5 + i}</value>"
        f"</Data><Data name='SITE'><value>2</value></Data><Data name='drive'><value>{i * 4}"
        f"</value></Data></ExtendedData><Point><coordinates>{lo},{la}</coordinates></Point>"
        "</Placemark>" for i, (lo, la) in enumerate(zip(lon, lat, strict=True)))
    f = tmp_path / "h.kml"
    f.write_text("<?xml version='1.0'?><kml xmlns='http://www.opengis.net/kml/2.2'><Document>"
                 f"{marks}</Document></kml>")
    t = read_traverse(f, site=site)
    np.testing.assert_allclose(t.xy, [[0, 0], [10, 5]], atol=1e-5)
    assert t.sol.tolist() == [5, 6] and t.drive.tolist() == [0, 4]
    assert t.props is not None and t.props[1]["Name"] == "p1"


def test_geojson_by_hand_and_projected_gpkg(tmp_path: Path, site: SiteFrame,
                                            points: dict) -> None:
    feats = [{"type": "Feature", "geometry": {"type": "Point", "coordinates": [lo, la]},
              "properties": {"sol": int(s), "site": 1, "drive": int(d)}}
             for lo, la, s, d in zip(points["lon"], points["lat"], points["sol"],
                                     points["drive"], strict=True)]
    f = tmp_path / "h.json"
    f.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    np.testing.assert_allclose(read_traverse(f, site=site).xy, points["xy"], atol=1e-5)
    # a GeoPackage in a projected Mars CRS is read in it
    e, n = site.to_projected(points["xy"][:, 0], points["xy"][:, 1])
    g = np.array(list(shapely.to_wkb(shapely.points(np.column_stack([e, n])))), dtype=object)
    gp = tmp_path / "proj.gpkg"
    write(gp, g, [points["sol"].astype("int32")], ["sol"], geometry_type="Point",
          crs=site.crs_wkt, driver="GPKG")
    np.testing.assert_allclose(read_traverse(gp, site=site).xy, points["xy"], atol=1e-6)


def _mer_csv(path: Path, rows: list[tuple]) -> Path:
    head = "SITE,DRIVE,START_SOL,END_SOL,RAW_X,RAW_Y,RAW_Z,CORRECTED_X,CORRECTED_Y"
    path.write_text(head + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return path


def test_mer_table_continuous_and_per_site(tmp_path: Path) -> None:
    # projected CORRECTED positions in Spirit's frame (eqc 175.5E), RAW east/north
    e0, n0 = -1432.26, -863385.06
    raw = [(0.0, 0.0), (10.0, 0.0), (20.0, 5.0), (20.0, 5.0), (30.0, 5.0)]
    cor = [(e0 + x * 0.9, n0 + y * 0.9) for x, y in raw]
    sites = [1, 1, 1, 2, 2]
    rows = [(s, i * 2, 1 + i, 1 + i, x, y, 0, cx, cy)
            for i, (s, (x, y), (cx, cy)) in enumerate(zip(sites, raw, cor, strict=True))]
    t, s = read_traverse_with_site(_mer_csv(tmp_path / "a.csv", rows), site=None)
    # the table's central meridian, true scale at the site: RAW ground metres stay metres
    assert s.eqc_parameters()["lon_c"] == 175.5 and s.eqc_parameters()["lat_ts"] == s.lat0
    np.testing.assert_allclose(t.xy - t.xy[0], np.asarray(raw), atol=1e-4)
    assert t.corrected_xy is not None
    # CORRECTED is in the table's lat_ts = 0 projection: east is cos(lat) shorter in the site's
    k = math.cos(math.radians(s.lat0))
    np.testing.assert_allclose(t.corrected_xy - t.corrected_xy[0],
                               np.asarray(raw) * 0.9 * [k, 1.0], atol=1e-4)
    assert t.props is not None and t.props[0]["per_site_frames"] is False
    # the same path with RAW restarted at each site (site 2's frame origin at (20, 5))
    rows2 = [r if r[0] == 1 else (*r[:4], r[4] - 20.0, r[5] - 5.0, *r[6:]) for r in rows]
    t2, _ = read_traverse_with_site(_mer_csv(tmp_path / "b.csv", rows2), site=None)
    assert t2.props is not None and t2.props[0]["per_site_frames"] is True
    np.testing.assert_allclose(t2.xy, t.xy, atol=1e-6)
    # --convention mer contradicts the CORRECTED columns: refused with the fix named
    with pytest.raises(InputError, match="pass --convention enu"):
        read_traverse(tmp_path / "a.csv", site=None, convention="mer")


def test_mer_unknown_frame_needs_crs(tmp_path: Path) -> None:
    rows = [(1, 0, 1, 1, 0.0, 0.0, 0, 100.0, 5000.0), (1, 2, 1, 1, 1.0, 0.0, 0, 101.0, 5000.0)]
    f = _mer_csv(tmp_path / "m.csv", rows)
    with pytest.raises(InputError, match="pass --crs"):
        read_traverse(f, site=None)
    t = read_traverse(f, site=None, crs="+proj=eqc +lon_0=10 +R=3396190 +units=m +no_defs")
    np.testing.assert_allclose(t.xy, t.corrected_xy, atol=1e-6)


@pytest.mark.parametrize("text, msg", [
    ("", "the file is empty"),
    ("sol,site\n", "no data rows"),
    ("sol,foo,bar\n1,2,3\n", "no position columns"),
    ("site,drive,x,y\n1,0,0,0\n1,2,abc,1\n", r"line 3: column 'x' value 'abc' is not a number"),
    ("site,drive,x,y\n1,0,0,0\n1,2,nan,1\n", "line 3: position is missing or not finite"),
    ("site,drive,x,y\n1,0,0,0\n1,2,,1\n", "line 3: column 'x' is empty"),
    ("site,drive,x,y\n1,0,0,0\n1,2,1\n", "line 3: 3 fields"),
    ("site,drive,x,y\n1.5,0,0,0\n", "not an integer"),
])
def test_bad_csv(tmp_path: Path, site: SiteFrame, text: str, msg: str) -> None:
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(InputError, match=msg) as err:
        read_traverse(f, site=site)
    assert str(f) in str(err.value)


def test_bad_inputs_misc(tmp_path: Path, site: SiteFrame) -> None:
    with pytest.raises(InputNotFoundError):
        read_traverse(tmp_path / "missing.csv", site=site)
    f = tmp_path / "t.xyz"
    f.write_text("x,y\n1,2\n")
    with pytest.raises(InputError, match="unknown traverse format"):
        detect_format(f)
    with pytest.raises(InputError, match="unknown traverse format"):
        read_traverse(f, site=site, fmt="dxf")
    t = read_traverse(f, site=site, fmt="csv")
    np.testing.assert_allclose(t.xy, [[1.0, 2.0]], rtol=1e-6)
    with pytest.raises(InputError, match="no site yet"):
        read_traverse(f, site=None, fmt="csv")
    g = tmp_path / "bad.geojson"
    g.write_text("{not json")
    with pytest.raises(InputError, match=r"bad\.geojson"):
        read_traverse(g, site=site)
    poly = tmp_path / "poly.geojson"
    poly.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {},
         "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 0]]]}}]}))
    with pytest.raises(InputError, match="feature 1: Polygon"):
        read_traverse(poly, site=site)
    with pytest.raises(InputError, match="Notebook"):
        read_traverse(tmp_path / "t.xyz", site=site, fmt="mer")
    with pytest.raises(InputError, match="CRS"):
        read_traverse(f, site=site, fmt="csv", crs="NOT_A:CRS")
