"""WMTS 1.0.0 and TileJSON, read by GDAL's own WMTS driver from a real running server."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from xml.etree import ElementTree as ET

import httpx
import numpy as np
import pytest
import rasterio
from affine import Affine

from rovermap.body import SiteFrame
from tests.conftest import running_server

WMTS = "/wmts/1.0.0/WMTSCapabilities.xml"
NS = {"w": "http://www.opengis.net/wmts/1.0", "ows": "http://www.opengis.net/ows/1.1"}
W, H, RES = 700, 500, 0.5


def _gdal(*args: str, cache: Path) -> str:
    """A GDAL command-line tool; its WMTS tile cache goes to ``cache`` (not ./gdalwmscache)."""
    exe = shutil.which(args[0])
    if exe is None:
        pytest.fail(f"{args[0]} is not installed: `make test` installs gdal-bin")
    env = {**os.environ, "GDAL_DEFAULT_WMS_CACHE_PATH": str(cache)}
    r = subprocess.run([exe, *args[1:]], capture_output=True, text=True, timeout=120, env=env,
                       cwd=cache.parent)
    assert r.returncode == 0, r.stderr
    return r.stdout


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 700 x 500 RGB GeoTIFF at 0.5 m/px in a Mars equirectangular CRS (Gusev)."""
    d = tmp_path_factory.mktemp("wmts")
    frame = SiteFrame.from_reference(-14.64, 175.47)
    e0, n0 = frame.origin
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (3, H, W), dtype=np.uint8)
    f = d / "ortho.tif"
    with rasterio.open(f, "w", driver="GTiff", width=W, height=H, count=3, dtype="uint8",
                       crs=frame.crs_wkt,
                       transform=Affine(RES, 0, e0 - 100.25, 0, -RES, n0 + 80.75)) as ds:
        ds.write(img)
    return f


@pytest.fixture(scope="module")
def url(source: Path) -> Iterator[str]:
    data = source.parent / "data"
    r = subprocess.run([sys.executable, "-m", "rovermap", "--data", str(data), "basemap", "add",
                        str(source), "--name", "ortho", "--format", "png", "--no-progress"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    with running_server(data) as u:
        yield u


def test_capabilities_document(url: str) -> None:
    r = httpx.get(url + WMTS)
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/xml")
    root = ET.fromstring(r.content)
    layer = root.find("w:Contents/w:Layer", NS)
    assert layer is not None
    assert layer.findtext("ows:Identifier", namespaces=NS) == "ortho"
    tmpl = layer.find("w:ResourceURL", NS)
    assert tmpl is not None
    assert tmpl.get("template", "").startswith(url + "/tiles/ortho/")
    assert tmpl.get("template", "").endswith("{TileMatrix}/{TileCol}/{TileRow}.png")
    tms = root.find("w:Contents/w:TileMatrixSet", NS)
    assert tms is not None
    assert tms.findtext("ows:SupportedCRS", namespaces=NS, default="").startswith("PROJCRS[")
    matrices = tms.findall("w:TileMatrix", NS)
    # 700 px wide: level 2 (finest) is 3 x 2 tiles, level 0 one tile
    assert [m.findtext("w:MatrixWidth", namespaces=NS) for m in matrices] == ["1", "2", "3"]


def test_gdal_opens_the_service(url: str, tmp_path: Path) -> None:
    # one layer: GDAL opens it at once
    out = _gdal("gdalinfo", f"WMTS:{url}{WMTS}", cache=tmp_path / "cache")
    assert f"Size is {W}, {H}" in out
    assert "Mars equirectangular" in out


def test_gdal_translate_at_full_resolution_matches_the_source(url: str, source: Path,
                                                              tmp_path: Path) -> None:
    out = tmp_path / "copy.tif"
    _gdal("gdal_translate", "-q", f"WMTS:{url}{WMTS},layer=ortho", str(out),
          cache=tmp_path / "cache")
    with rasterio.open(source) as a, rasterio.open(out) as b:
        assert (b.width, b.height) == (W, H)
        assert b.transform.almost_equals(a.transform, precision=1e-6)
        assert b.crs == a.crs
        np.testing.assert_array_equal(b.read([1, 2, 3]), a.read())
        assert (b.read(4) == 255).all()


def test_tilejson(url: str) -> None:
    tj = httpx.get(url + "/api/layers/ortho/tilejson.json").json()
    assert tj["tilejson"] == "3.0.0"
    assert tj["maxzoom"] == 2 and tj["minzoom"] == 0
    tile = tj["tiles"][0].format(z=2, x=2, y=1)
    assert httpx.get(tile).status_code == 200
    w, s, e, n = tj["bounds"]
    assert -180 <= w < e <= 180 and -90 <= s < n <= 90
    assert abs(tj["center"][1] - (s + n) / 2) < 1e-6
    assert tj["rovermap"]["resolutions"] == [2.0, 1.0, 0.5]
    assert json.loads(json.dumps(tj)) == tj
    assert httpx.get(url + "/api/layers/nope/tilejson.json").status_code == 404
