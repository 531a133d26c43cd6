"""Tests for rovermap.raster: opening, stretching, DEM rendering, point queries."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import numpy as np
import pytest
import rasterio

from rovermap.body import SiteFrame
from rovermap.errors import InputError, InputNotFoundError
from rovermap.project import Project
from rovermap.pyramid import add_image_layer
from rovermap.raster import (
    apply_affine,
    colour_ramp,
    hillshade,
    open_raster,
    query_layers,
    sample_point,
    stretch_to_uint8,
)
from tests.conftest import realdata

_spec = importlib.util.spec_from_file_location(
    "pyramid_rasters", Path(__file__).parent / "data" / "pyramid_rasters.py")
assert _spec is not None and _spec.loader is not None
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)


# -- pure functions ----------------------------------------------------------------------------
def test_hillshade_flat_is_sin_altitude() -> None:
    hs = hillshade(np.full((4, 5), 123.0), 2.0, altitude=30.0)
    assert hs.shape == (4, 5)
    np.testing.assert_allclose(hs, 0.5)


def test_hillshade_slope_facing_the_sun_is_brighter() -> None:
    # a plane rising to the south-east faces north-west, towards the default sun (az 315)
    yy, xx = np.mgrid[0:9, 0:9].astype(float)
    plane = xx + yy  # rises east (x) and south (row)
    facing = hillshade(plane, 1.0)[4, 4]
    away = hillshade(-plane, 1.0)[4, 4]
    assert facing > 0.95 > 0.7071 > away
    # steeper cells: the gradient scales with 1 / cell size
    assert hillshade(plane, 0.5)[4, 4] != pytest.approx(facing)


def test_hillshade_nan_propagates_and_bad_shape() -> None:
    z = np.zeros((5, 5))
    z[2, 2] = np.nan
    hs = hillshade(z, 1.0)
    assert np.isnan(hs[1:4, 1:4]).all() and np.isfinite(hs[0]).all()
    with pytest.raises(InputError):
        hillshade(np.zeros(5), 1.0)


def test_colour_ramp_and_stretch() -> None:
    rgb = colour_ramp(np.linspace(0, 10, 11), 0, 10)
    assert rgb.shape == (11, 3) and rgb.dtype == np.uint8
    assert len({tuple(c) for c in rgb}) == 11
    assert stretch_to_uint8(np.array([5, 10, 15]), 5, 15).tolist() == [0, 128, 255]


# -- opening -----------------------------------------------------------------------------------
def test_open_raster_errors(tmp_path: Path) -> None:
    with pytest.raises(InputNotFoundError, match=r"nope\.tif"):
        open_raster(tmp_path / "nope.tif")
    txt = tmp_path / "notes.tif"
    txt.write_text("this is not an image\n")
    with pytest.raises(InputError, match=r"notes\.tif.*not an image"):
        open_raster(txt)
    with pytest.raises(InputError, match="folder"):
        open_raster(tmp_path)


def test_open_pds3_img_with_detached_label(tmp_path: Path) -> None:
    data = R.texture(40, 60, 1, "uint16")
    lbl = R.write_pds3(tmp_path / "ESP_TEST.IMG", data)
    assert lbl.suffix == ".LBL"
    for p in (lbl, tmp_path / "ESP_TEST.IMG"):
        with open_raster(p) as ds:
            assert (ds.width, ds.height, ds.count) == (60, 40, 1)
            assert ds.crs is not None
            np.testing.assert_array_equal(ds.read(1), data[0])


# -- point queries -----------------------------------------------------------------------------
@pytest.fixture
def rgb_tif(tmp_path: Path) -> Path:
    return R.write_geotiff(tmp_path / "rgb.tif", R.texture(120, 200, 3), res=0.5)


def test_sample_point(rgb_tif: Path) -> None:
    data = R.texture(120, 200, 3)
    with rasterio.open(rgb_tif) as ds:
        site = SiteFrame.from_crs(ds.crs.to_wkt(), 0.0, 0.0)
    e0, n0 = site.origin
    # the centre of pixel (row 7, col 11)
    x, y = R.E0 + (11 + 0.5) * 0.5 - e0, R.N0 - (7 + 0.5) * 0.5 - n0
    assert sample_point(rgb_tif, x, y, site) == [float(v) for v in data[:, 7, 11]]
    assert sample_point(rgb_tif, x - 1e4, y, site) is None


def test_sample_point_other_crs_and_nodata(tmp_path: Path) -> None:
    z = np.arange(100, dtype=np.float32).reshape(10, 10)
    z[0, 0] = -32767
    f = R.write_geotiff(tmp_path / "dem.tif", z[None], res=1.0, nodata=-32767)
    # a site in a different equirectangular projection (centred on Gale)
    with rasterio.open(f) as ds:
        native = SiteFrame.from_crs(ds.crs.to_wkt(), 0.0, 0.0)
        centre_46 = apply_affine(ds.transform, 6.5, 4.5)
        centre_0 = apply_affine(ds.transform, 0.5, 0.5)
    lon, lat = native.to_lonlat(*native.from_projected(*centre_46))
    site = SiteFrame.from_reference(float(lat), float(lon))
    assert not site.crs.equals(native.crs)
    assert sample_point(f, 0.0, 0.0, site) == [46.0]
    assert sample_point(f, 1e5, 0.0, site) is None
    xs, ys = site.from_lonlat(*native.to_lonlat(*native.from_projected(*centre_0)))
    assert sample_point(f, float(xs), float(ys), site) is None  # nodata


def test_query_layers_image_and_dem(tmp_path: Path) -> None:
    src = R.write_geotiff(tmp_path / "img.tif", R.texture(300, 400, 3), res=1.0)
    dem = R.write_dem(tmp_path / "dem.tif", h=300, w=400, res=1.0)
    proj = Project(tmp_path / "data")
    lay = add_image_layer(proj, src, fmt="png", progress=False)
    add_image_layer(proj, dem, kind="dem", progress=False)
    data = R.texture(300, 400, 3)
    with rasterio.open(dem) as ds:
        heights = ds.read(1)
    # site (0, 0) is the image centre: pixel (row 150, col 200)
    q = query_layers(proj, 0.5, -0.5)
    assert q["pixels"] == [{"layer": lay["id"], "name": "img",
                            "value": [float(v) for v in data[:, 150, 200]]}]
    assert q["elevation"]["layer"] == "dem"
    assert q["elevation"]["value"] == pytest.approx(float(heights[150, 200]))
    # nodata corner of the DEM: no elevation; far away: nothing at all
    corner = query_layers(proj, -199.5, 149.5)
    assert corner["elevation"] is None and len(corner["pixels"]) == 1
    assert query_layers(proj, 1e5, 1e5) == {"pixels": [], "elevation": None}
    # the source is gone: the value comes from the full-resolution (lossless PNG) tile
    src.unlink()
    assert query_layers(proj, 0.5, -0.5)["pixels"][0]["value"] == \
        [float(v) for v in data[:, 150, 200]]


def test_query_real_gale_dem(tmp_path: Path) -> None:
    realdata(R.REAL_DEM)
    dem = tmp_path / "missionDEM.tif"
    shutil.copy(R.REAL_DEM, dem)
    proj = Project(tmp_path / "data")
    add_image_layer(proj, dem, kind="dem", progress=False)
    with rasterio.open(R.REAL_DEM) as ds:
        z = ds.read(1)
        assert (ds.width, ds.height) == (348, 337)
    # site (0, 0) is the DEM centre (col 174, row 168.5): (0.5, -0.5) is in pixel (169, 174)
    v = query_layers(proj, 0.5, -0.5)["elevation"]["value"]
    assert v == pytest.approx(float(z[169, 174]))


def test_query_skips_an_image_layer_without_a_pyramid(tmp_path: Path) -> None:
    """A layer registered before its pyramid was built (no grid in its info) has no value
    to show: the query answers without it instead of failing (found by the API fuzzer)."""
    from tests.conftest import make_project

    p = make_project(tmp_path / "site", n=10)
    p.add_layer("base", "Base", "image", {"kind": "image", "extent": [0, 0, 1, 1]})
    assert query_layers(p, 0.0, 1.0)["pixels"] == []
    p.close()
