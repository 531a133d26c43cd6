"""Ground distances and the local scale at Gusev, Gale, Jezero and a synthetic 70 N site
(issue 10 item 3), and the one CRS policy (issue 14 item 3)."""

from __future__ import annotations

import math

import numpy as np
import pyproj
import pytest

from rovermap.body import MARS, SiteFrame, check_body_crs, resolve_crs
from rovermap.errors import InputError

SITES = {"Gusev": (-14.6, 175.47), "Gale": (-4.6, 137.44), "Jezero": (18.4, 77.45),
         "synthetic 70N": (70.0, 10.0)}
GEOD = pyproj.Geod(a=MARS.radius_m, b=MARS.radius_m)


def _walk(seed: int, n: int = 400, step: float = 40.0) -> np.ndarray:
    """A random rover walk in ground metres (east, north), steps of 1..step m."""
    rng = np.random.default_rng(seed)
    heading = np.cumsum(rng.normal(0, 0.6, n))
    length = rng.uniform(1.0, step, n)
    steps = np.column_stack([np.sin(heading), np.cos(heading)]) * length[:, None]
    return np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])


@pytest.mark.parametrize("name", list(SITES))
@pytest.mark.parametrize("lat_ts", ["site", 0.0])
def test_ground_distance_is_geod_within_0_1_percent(name: str, lat_ts: str | float) -> None:
    lat, lon = SITES[name]
    site = SiteFrame.from_reference(lat=lat, lon=lon,
                                    lat_ts=None if lat_ts == "site" else float(lat_ts))
    rng = np.random.default_rng(1)
    a = rng.uniform(-3000, 3000, (200, 2))
    b = a + rng.uniform(-2000, 2000, (200, 2))
    got = site.ground_distance(a[:, 0], a[:, 1], b[:, 0], b[:, 1])
    lo1, la1 = site.to_lonlat(a[:, 0], a[:, 1])
    lo2, la2 = site.to_lonlat(b[:, 0], b[:, 1])
    want = GEOD.inv(lo1, la1, lo2, la2)[2]
    np.testing.assert_allclose(got, want, rtol=1e-9)
    # ... and the old plane distance in site metres is off wherever lat_ts is not the site's
    plane = np.hypot(*(b - a).T)
    if lat_ts == 0.0 and abs(lat) > 10:
        assert np.median(np.abs(plane / got - 1)) > 1e-2


@pytest.mark.parametrize("name", list(SITES))
@pytest.mark.parametrize("lat_ts", ["site", 0.0])
def test_place_ground_keeps_every_drive_length(name: str, lat_ts: str | float) -> None:
    """RAW odometry placed with the local scale: each step on the sphere is as long as driven."""
    lat, lon = SITES[name]
    site = SiteFrame.from_reference(lat=lat, lon=lon,
                                    lat_ts=None if lat_ts == "site" else float(lat_ts))
    walk = _walk(hash(name) % 1000)
    xy = site.place_ground((120.0, -80.0), walk)
    driven = np.hypot(*np.diff(walk, axis=0).T)
    ground = site.ground_distance(xy[:-1, 0], xy[:-1, 1], xy[1:, 0], xy[1:, 1])
    assert np.abs(ground / driven - 1).max() < 1e-3
    assert abs(site.path_length(xy) / driven.sum() - 1) < 1e-4
    np.testing.assert_allclose(xy[0], [120.0, -80.0] + walk[0])


@pytest.mark.parametrize("name", list(SITES))
def test_local_scale(name: str) -> None:
    lat, lon = SITES[name]
    eq = SiteFrame.from_reference(lat=lat, lon=lon, lat_ts=0.0)
    kx, ky = eq.local_scale(0.0)
    assert float(kx) == pytest.approx(1 / math.cos(math.radians(lat)), rel=1e-9)
    assert float(ky) == 1.0
    here = SiteFrame.from_reference(lat=lat, lon=lon)
    assert [float(v) for v in here.local_scale(0.0)] == pytest.approx([1.0, 1.0], abs=1e-12)
    # a non-equirectangular site CRS is measured numerically
    stere = SiteFrame.from_crs(f"+proj=stere +lat_0={lat} +lon_0={lon} +R=3396190 +units=m",
                               lat=lat, lon=lon)
    assert [float(v) for v in stere.local_scale(0.0)] == pytest.approx([1.0, 1.0], abs=1e-6)


def test_body_distance_degree_of_equator() -> None:
    assert float(MARS.distance(0, 0, 1, 0)) == pytest.approx(MARS.radius_m * math.pi / 180)


def test_crs_policy() -> None:
    assert check_body_crs("IAU_2015:49900", MARS, where="f.csv").is_geographic
    for crs in ("EPSG:4326", "EPSG:32633", "+proj=longlat +R=6371000"):
        with pytest.raises(InputError, match=r"f\.csv: CRS .* not on Mars .* pass --crs "
                                             r"IAU_2015:49900"):
            check_body_crs(crs, MARS, where="f.csv")
    with pytest.raises(InputError, match=r"f\.csv: CRS .* is a CRS of another body"):
        check_body_crs("+proj=longlat +R=1737400", MARS, where="f.csv")  # the Moon
    with pytest.raises(InputError, match=r"f\.csv: unknown CRS 'NOPE:1'"):
        check_body_crs("NOPE:1", MARS, where="f.csv")
    # the file's CRS: stated is checked, implied (GeoJSON/KML) is the body's lon/lat
    assert resolve_crs("f.geojson", body=MARS, stated="EPSG:4326", implied=True) is None
    with pytest.raises(InputError, match=r"the file's CRS"):
        resolve_crs("f.gpkg", body=MARS, stated="EPSG:4326")
    # --crs wins over what the file says, and is checked too
    got = resolve_crs("f.gpkg", body=MARS, stated="EPSG:4326", user="IAU_2015:49900")
    assert got is not None and got.equals(MARS.crs)
    with pytest.raises(InputError, match=r"\(--crs\)"):
        resolve_crs("f.csv", body=MARS, user="EPSG:4326")
