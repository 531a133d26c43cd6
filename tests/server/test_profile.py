"""Elevation tiles (Terrarium) and /api/profile from a real running server over a real DEM."""

from __future__ import annotations

import io
import math
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
import rasterio
from affine import Affine
from PIL import Image

from rovermap.body import SiteFrame
from rovermap.elevation import terrarium_decode
from tests.conftest import running_server

W, H, RES = 600, 400, 1.0
SLOPE = 0.1  # heights rise 0.1 m per projected metre east


@pytest.fixture(scope="module")
def dem(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 600 x 400 px float32 DEM, a plane rising eastwards, a nodata hole in the middle."""
    d = tmp_path_factory.mktemp("elev")
    frame = SiteFrame.from_reference(-4.59, 137.44)  # Gale
    e0, n0 = frame.origin
    col = np.arange(W)[None, :] + 0.5
    z = np.broadcast_to(-4000.0 + SLOPE * (col - W / 2) * RES, (H, W)).astype(np.float32).copy()
    z[190:210, 290:310] = -32767.0
    f = d / "gale-dem.tif"
    with rasterio.open(f, "w", driver="GTiff", width=W, height=H, count=1, dtype="float32",
                       crs=frame.crs_wkt, nodata=-32767.0,
                       transform=Affine(RES, 0, e0 - W / 2 * RES, 0, -RES, n0 + H / 2 * RES)) as ds:
        ds.write(z[None])
    return f


@pytest.fixture(scope="module")
def url(dem: Path) -> Iterator[str]:
    data = dem.parent / "data"
    r = subprocess.run([sys.executable, "-m", "rovermap", "--data", str(data), "basemap", "add",
                        str(dem), "--dem", "--name", "gale", "--no-progress"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    with running_server(data) as u:
        yield u


def _tile(url: str, z: int, x: int, y: int) -> np.ndarray:
    r = httpx.get(f"{url}/api/layers/gale/elevation/{z}/{x}/{y}.png")
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    return terrarium_decode(np.asarray(Image.open(io.BytesIO(r.content)).convert("RGBA")))


def test_full_resolution_tiles_are_the_dem(url: str, dem: Path) -> None:
    with rasterio.open(dem) as ds:
        src = ds.read(1, masked=True).filled(np.nan)
    tj = httpx.get(f"{url}/api/layers/gale/elevation/tilejson.json").json()
    assert tj["encoding"] == "terrarium" and tj["tilejson"] == "3.0.0"
    z = tj["maxzoom"]
    assert z == 2
    got = np.full((512, 768), np.nan, dtype=np.float32)
    for x in range(3):
        for y in range(2):
            got[y * 256:(y + 1) * 256, x * 256:(x + 1) * 256] = _tile(url, z, x, y)
    got = got[:H, :W]
    assert np.array_equal(np.isnan(got), np.isnan(src))
    assert np.nanmax(np.abs(got - src)) <= 1 / 512 + 1e-3
    assert np.isnan(_tile(url, z, 2, 1)[200:, :]).all()  # beyond the DEM: no data


def test_coarse_tiles_average_the_dem(url: str, dem: Path) -> None:
    with rasterio.open(dem) as ds:
        src = ds.read(1, masked=True)
    top = _tile(url, 0, 0, 0)  # 4 m / px: 150 x 100 px of data
    assert np.isnan(top[100:, :]).all() and np.isnan(top[:, 150:]).all()
    want = src[:4, :4].mean()
    assert top[0, 0] == pytest.approx(float(want), abs=0.01)
    r = httpx.get(f"{url}/api/layers/gale/elevation/3/0/0.png")
    assert r.status_code == 404
    etag = httpx.get(f"{url}/api/layers/gale/elevation/0/0/0.png").headers["etag"]
    assert httpx.get(f"{url}/api/layers/gale/elevation/0/0/0.png",
                     headers={"If-None-Match": etag}).status_code == 304


def test_profile_along_a_line(url: str) -> None:
    r = httpx.get(f"{url}/api/profile", params={"line": "-200,50,200,50", "n": 101})
    assert r.status_code == 200, r.text
    p = r.json()
    assert p["n"] == 101 and len(p["distance_m"]) == 101
    frame = SiteFrame.from_reference(-4.59, 137.44)
    assert p["length_m"] == pytest.approx(float(frame.ground_distance(-200, 50, 200, 50)),
                                          abs=1e-3)
    assert p["distance_m"][0] == 0 and p["distance_m"][-1] == pytest.approx(p["length_m"])
    d = p["dem"]
    assert d["layer"] == "gale"
    z = np.array([np.nan if v is None else v for v in d["elevation"]])
    assert z[0] == pytest.approx(-4000 - 200 * SLOPE, abs=0.06)
    assert z[-1] == pytest.approx(-4000 + 200 * SLOPE, abs=0.06)
    # ground metres are projected metres scaled by cos(lat)/cos(lat_ts): here ~1
    slope = np.array([np.nan if v is None else v for v in d["slope_deg"]])
    assert np.nanmedian(slope) == pytest.approx(math.degrees(math.atan(SLOPE)), abs=0.05)
    assert d["gain_m"] == pytest.approx(40.0, abs=0.2) and d["loss_m"] < 0.05
    assert p["navcam"] is None
    # through the nodata hole: gaps are null, not zeros
    hole = httpx.get(f"{url}/api/profile", params={"line": "-50,0,50,0", "n": 101}).json()
    assert None in hole["dem"]["elevation"]


@pytest.mark.parametrize("query", ["", "line=1,2,3", "line=0,0,0,0", "line=a,b,c,d",
                                   "line=0,0,1,1&n=1", "line=0,0,1,1&layer=nope"])
def test_profile_bad_requests(url: str, query: str) -> None:
    r = httpx.get(f"{url}/api/profile?{query}")
    assert r.status_code in (400, 404) and "error" in r.json()


def test_wmts_lists_the_heights_and_gdal_reads_them_back(url: str, dem: Path,
                                                         tmp_path: Path) -> None:
    """GDAL's WMTS driver copies the ``gale-heights`` layer at full resolution; decoded, it is
    the DEM to the Terrarium step (1/256 m), with its hole kept as no data."""
    import os
    import shutil

    wmts = f"{url}/wmts/1.0.0/WMTSCapabilities.xml"
    assert "<ows:Identifier>gale-heights</ows:Identifier>" in httpx.get(wmts).text
    exe = shutil.which("gdal_translate")
    assert exe is not None, "gdal_translate is not installed: `make test` installs gdal-bin"
    out = tmp_path / "heights.tif"
    r = subprocess.run([exe, "-q", f"WMTS:{wmts},layer=gale-heights", str(out)],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path,
                       env={**os.environ, "GDAL_DEFAULT_WMS_CACHE_PATH": str(tmp_path / "c")})
    assert r.returncode == 0, r.stderr
    with rasterio.open(dem) as a, rasterio.open(out) as b:
        assert (b.width, b.height) == (W, H) and b.count == 4
        assert b.transform.almost_equals(a.transform, precision=1e-6)
        z = a.read(1)
        got = terrarium_decode(np.moveaxis(b.read(), 0, -1))
    hole = z == -32767.0
    assert np.isnan(got[hole]).all() and np.isfinite(got[~hole]).all()
    assert np.abs(got[~hole] - z[~hole]).max() <= 1 / 256
