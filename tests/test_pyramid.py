"""Tests for rovermap.pyramid: tile pyramids of orbital images and DEMs (paper section II)."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import pyvips
import rasterio

from rovermap.body import SiteFrame, equirectangular_crs
from rovermap.errors import DiskSpaceError, InputError, InputNotFoundError, NotFoundError
from rovermap.layers import LEGACY_BUILD, is_build_id
from rovermap.project import Project
from rovermap.pyramid import (
    PyramidOptions,
    add_image_layer,
    build_pyramid,
    level_shape,
    max_zoom_for,
    remove_layer,
)
from rovermap.raster import apply_affine
from tests.conftest import realdata

_spec = importlib.util.spec_from_file_location(
    "pyramid_rasters", Path(__file__).parent / "data" / "pyramid_rasters.py")
assert _spec is not None and _spec.loader is not None
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)

CONTRACT_KEYS = {"kind", "format", "ext", "tile_size", "width", "height", "max_zoom",
                 "resolution", "extent", "path", "bands", "dtype", "source"}


def tiles_of(dest: Path, info: dict[str, Any]) -> dict[int, set[tuple[int, int]]]:
    out: dict[int, set[tuple[int, int]]] = {}
    for f in dest.glob(f"*/*/*.{info['ext']}"):
        z, x, y = int(f.parent.parent.name), int(f.parent.name), int(f.stem)
        out.setdefault(z, set()).add((x, y))
    return out


def check_layout(dest: Path, info: dict[str, Any]) -> None:
    """Levels, tile counts and tile sizes as docs/api.md says."""
    ts, zmax = info["tile_size"], info["max_zoom"]
    assert zmax == max_zoom_for(info["width"], info["height"], ts)
    tiles = tiles_of(dest, info)
    assert sorted(tiles) == list(range(zmax + 1))
    for z, xy in tiles.items():
        w, h = level_shape(info["width"], info["height"], zmax, z)
        nx, ny = math.ceil(w / ts), math.ceil(h / ts)
        assert xy == {(x, y) for x in range(nx) for y in range(ny)}, z
    assert tiles[0] == {(0, 0)}
    for f in dest.glob(f"*/*/*.{info['ext']}"):
        im = pyvips.Image.new_from_file(str(f))
        assert (im.width, im.height) == (ts, ts), f
    leftovers = {p.name for p in dest.iterdir()} - {str(z) for z in tiles} - {"pyramid.json"}
    assert not leftovers
    on_disk = json.loads((dest / "pyramid.json").read_text())
    assert on_disk == info
    assert set(info) >= CONTRACT_KEYS
    assert info["dtype"] == "uint8" and info["path"] == "{z}/{x}/{y}." + info["ext"]


def mosaic_level(dest: Path, info: dict[str, Any], z: int) -> np.ndarray:
    """Reassemble level z from its tiles as a (rows, cols, bands) array."""
    ts = info["tile_size"]
    w, h = level_shape(info["width"], info["height"], info["max_zoom"], z)
    nx, ny = math.ceil(w / ts), math.ceil(h / ts)
    rows = []
    for y in range(ny):
        row = []
        for x in range(nx):
            im = pyvips.Image.new_from_file(str(dest / f"{z}/{x}/{y}.{info['ext']}"))
            a = im.numpy()
            row.append(a if a.ndim == 3 else a[:, :, None])
        nb = max(r.shape[2] for r in row)
        row = [np.concatenate([r, np.full((*r.shape[:2], 1), 255, np.uint8)], axis=2)
               if r.shape[2] < nb else r for r in row]
        rows.append(np.concatenate(row, axis=1))
    nb = max(r.shape[2] for r in rows)
    rows = [np.concatenate([r, np.full((*r.shape[:2], 1), 255, np.uint8)], axis=2)
            if r.shape[2] < nb else r for r in rows]
    return np.concatenate(rows, axis=0)


# -- GeoTIFF -----------------------------------------------------------------------------------
def test_geotiff_rgb_png_pixels_equal_source(tmp_path: Path) -> None:
    data = R.texture(600, 1000, 3)
    src = R.write_geotiff(tmp_path / "rgb.tif", data, res=0.25)
    dest = tmp_path / "tiles" / "rgb"
    info = build_pyramid(src, dest, PyramidOptions(fmt="png", progress=False))
    check_layout(dest, info)
    assert (info["width"], info["height"], info["max_zoom"]) == (1000, 600, 2)
    assert info["bands"] == 4 and info["kind"] == "image" and info["source"] == "rgb.tif"
    # site frame from the image: reference point at its centre
    assert info["extent"] == pytest.approx([-125.0, -75.0, 125.0, 75.0], abs=1e-6)
    assert info["resolution"] == 0.25
    full = mosaic_level(dest, info, 2)
    np.testing.assert_array_equal(full[:600, :1000, :3], np.moveaxis(data, 0, -1))
    assert (full[:600, :1000, 3] == 255).all()
    assert (full[600:, :, 3] == 0).all() and (full[:, 1000:, 3] == 0).all()
    # level 1: 2x2 box means of level 2
    lvl1 = mosaic_level(dest, info, 1)
    mean = np.moveaxis(data, 0, -1).reshape(300, 2, 500, 2, 3).astype(float).mean(axis=(1, 3))
    assert np.abs(lvl1[:300, :500, :3] - mean).max() <= 1.0


def test_jpeg_padding_is_black_and_webp_transparent(tmp_path: Path) -> None:
    src = R.write_geotiff(tmp_path / "g.tif", R.texture(300, 500, 1), res=1.0)
    info = build_pyramid(src, tmp_path / "j", PyramidOptions(fmt="jpeg", progress=False))
    check_layout(tmp_path / "j", info)
    assert info["ext"] == "jpg" and info["bands"] == 1
    edge = pyvips.Image.new_from_file(str(tmp_path / "j/1/1/1.jpg")).numpy()
    assert edge[60:, :].max() <= 8 and edge[:, 250:].max() <= 8  # 500x300: edge at 244, 44
    info = build_pyramid(src, tmp_path / "w", PyramidOptions(fmt="webp", progress=False))
    check_layout(tmp_path / "w", info)
    edge = pyvips.Image.new_from_file(str(tmp_path / "w/1/1/1.webp")).numpy()
    assert edge.shape[2] == 4
    assert (edge[50:, :, 3] == 0).all() and (edge[:40, :240, 3] == 255).all()


def test_nodata_becomes_transparent(tmp_path: Path) -> None:
    data = R.texture(200, 300, 1)
    data[0, :50, :60] = 0
    data[data == 0] = 0
    src = R.write_geotiff(tmp_path / "nd.tif", data, nodata=0)
    info = build_pyramid(src, tmp_path / "nd", PyramidOptions(fmt="png", progress=False))
    full = mosaic_level(tmp_path / "nd", info, info["max_zoom"])
    assert (full[:50, :60, -1] == 0).all()
    assert (full[:200, :300, -1] == (data[0] != 0) * 255).all()


def test_uint16_and_float_are_stretched(tmp_path: Path) -> None:
    for dtype in ("uint16", "float32"):
        data = R.texture(200, 300, 1, dtype)
        src = R.write_geotiff(tmp_path / f"{dtype}.tif", data)
        info = build_pyramid(src, tmp_path / dtype, PyramidOptions(fmt="png", progress=False))
        lo, hi = info["stretch"]
        assert np.percentile(data, 0.2) < lo < hi < np.percentile(data, 99.8)
        full = mosaic_level(tmp_path / dtype, info, info["max_zoom"])[:200, :300, 0]
        expect = np.clip(np.rint((data[0] - lo) * 255.0 / (hi - lo)), 0, 255)
        assert np.abs(full.astype(float) - expect).max() <= 1
        assert full.min() == 0 and full.max() == 255


def test_tile_size_and_single_tile(tmp_path: Path) -> None:
    src = R.write_geotiff(tmp_path / "s.tif", R.texture(100, 70, 3))
    info = build_pyramid(src, tmp_path / "one", PyramidOptions(progress=False))
    assert info["max_zoom"] == 0
    check_layout(tmp_path / "one", info)
    info = build_pyramid(src, tmp_path / "t32",
                         PyramidOptions(tile_size=32, fmt="jpeg", progress=False))
    assert info["max_zoom"] == 2 and info["tile_size"] == 32
    check_layout(tmp_path / "t32", info)


# -- JPEG 2000, PDS3, no georeferencing, reprojection --------------------------------------------
def test_jpeg2000_input(tmp_path: Path) -> None:
    data = R.texture(300, 520, 1)
    src = R.write_jp2(tmp_path / "ESP_TEST_RED.JP2", data)
    info = build_pyramid(src, tmp_path / "jp2", PyramidOptions(fmt="png", progress=False))
    check_layout(tmp_path / "jp2", info)
    assert info["extent"] == pytest.approx([-65.0, -37.5, 65.0, 37.5], abs=1e-6)
    full = mosaic_level(tmp_path / "jp2", info, info["max_zoom"])
    np.testing.assert_array_equal(full[:300, :520, 0], data[0])


@pytest.mark.parametrize("detached", [True, False])
def test_pds3_input(tmp_path: Path, detached: bool) -> None:
    data = R.texture(150, 1200, 1, "uint8" if not detached else "uint16")
    path = R.write_pds3(tmp_path / "PSP_TEST.IMG", data, res=0.5, detached=detached)
    info = build_pyramid(tmp_path / "PSP_TEST.IMG", tmp_path / "pds",
                         PyramidOptions(fmt="png", progress=False))
    check_layout(tmp_path / "pds", info)
    assert (info["width"], info["height"], info["resolution"]) == (1200, 150, 0.5)
    assert info["georef"] == "file"
    assert ("stretch" in info) == detached
    if not detached:
        full = mosaic_level(tmp_path / "pds", info, info["max_zoom"])
        np.testing.assert_array_equal(full[:150, :1200, 0], data[0])
    assert path.exists()


def test_no_georeferencing_refused_then_placed(tmp_path: Path) -> None:
    src = R.write_geotiff(tmp_path / "plain.tif", R.texture(100, 200, 1), crs=None)
    with pytest.raises(InputError, match=r"plain\.tif.*no georeferencing.*--pixel-size"):
        build_pyramid(src, tmp_path / "p", PyramidOptions(progress=False))
    assert not (tmp_path / "p").exists()
    with pytest.raises(InputError, match="go together"):
        build_pyramid(src, tmp_path / "p", PyramidOptions(pixel_size=0.5, progress=False))
    with pytest.raises(InputError, match="positive"):
        build_pyramid(src, tmp_path / "p",
                      PyramidOptions(pixel_size=-1, origin=(0, 0), progress=False))
    info = build_pyramid(src, tmp_path / "p",
                         PyramidOptions(pixel_size=0.5, origin=(10.0, 20.0), progress=False))
    assert info["extent"] == [10.0, -30.0, 110.0, 20.0] and info["georef"] == "manual"
    check_layout(tmp_path / "p", info)


def test_other_crs_is_reprojected_into_the_site(tmp_path: Path) -> None:
    data = R.texture(200, 300, 3)
    src = R.write_geotiff(tmp_path / "img.tif", data, res=1.0)
    with rasterio.open(src) as ds:
        native = SiteFrame.from_crs(ds.crs.to_wkt(), 0.0, 0.0)
        centre = apply_affine(ds.transform, 150.5, 100.5)
    lon, lat = native.to_lonlat(*native.from_projected(*centre))
    site = SiteFrame.from_reference(float(lat), float(lon))  # eqc centred on the image
    info = build_pyramid(src, tmp_path / "w", PyramidOptions(site=site, fmt="png", progress=False))
    check_layout(tmp_path / "w", info)
    assert info["reprojected"] is True
    xmin, ymin, xmax, ymax = info["extent"]
    # the image centre is the site origin; it is ~300 m wide (cos(lat) stretch of eqc lat_ts)
    assert (xmin + xmax) / 2 == pytest.approx(0.0, abs=2.0)
    assert (ymin + ymax) / 2 == pytest.approx(0.0, abs=2.0)
    assert 250 < xmax - xmin < 350 and 190 < ymax - ymin < 210
    same = build_pyramid(src, tmp_path / "n",
                         PyramidOptions(site=native, fmt="png", progress=False))
    assert same["reprojected"] is False


# -- DEMs --------------------------------------------------------------------------------------
def test_real_gale_dem_hillshade(tmp_path: Path) -> None:
    realdata(R.REAL_DEM)
    keep = tmp_path / "imports" / "gale.tif"
    info = build_pyramid(R.REAL_DEM, tmp_path / "dem",
                         PyramidOptions(kind="dem", dem_copy=keep, dem_ref="imports/gale.tif",
                                        fmt="png", progress=False))
    check_layout(tmp_path / "dem", info)
    assert info["kind"] == "dem" and info["dem"]["style"] == "hillshade"
    assert info["dem"]["file"] == "imports/gale.tif"
    with rasterio.open(R.REAL_DEM) as ds, rasterio.open(keep) as kept:
        z = ds.read(1, masked=True)
        assert kept.crs is not None and kept.dtypes[0] == "float32"
        k = kept.read(1, masked=True)
        assert kept.bounds == pytest.approx(ds.bounds)
    np.testing.assert_array_equal(k.mask, z.mask)
    np.testing.assert_array_equal(k.filled(0), z.filled(0))
    assert info["dem"]["min"] == pytest.approx(float(z.min()))
    assert info["dem"]["max"] == pytest.approx(float(z.max()))
    full = mosaic_level(tmp_path / "dem", info, info["max_zoom"])
    alpha = full[:337, :348, -1]
    np.testing.assert_array_equal(alpha == 0, np.ma.getmaskarray(z))
    assert full[:337, :348, 0][alpha > 0].std() > 5  # relief, not a flat grey


def test_synthetic_dem_colour(tmp_path: Path) -> None:
    src = R.write_dem(tmp_path / "hill.tif")
    info = build_pyramid(src, tmp_path / "c",
                         PyramidOptions(kind="dem", dem_style="colour", fmt="webp", progress=False))
    check_layout(tmp_path / "c", info)
    assert info["dem"]["file"] is None and info["dem"]["style"] == "colour"
    assert info["dem"]["max"] - info["dem"]["min"] == pytest.approx(40.0, abs=0.5)
    tile = pyvips.Image.new_from_file(str(tmp_path / "c/1/0/0.webp")).numpy()
    assert (tile[:20, :30, 3] == 0).all() and (tile[30:200, 40:250, 3] == 255).all()
    with pytest.raises(InputError, match="one band"):
        build_pyramid(R.write_geotiff(tmp_path / "rgb.tif", R.texture(20, 20, 3)), tmp_path / "x",
                      PyramidOptions(kind="dem", progress=False))


# -- bad input, disk space, atomicity -------------------------------------------------------------
def test_bad_inputs_name_the_file_and_leave_nothing(tmp_path: Path) -> None:
    out = tmp_path / "tiles" / "x"
    with pytest.raises(InputNotFoundError, match=r"missing\.tif"):
        build_pyramid(tmp_path / "missing.tif", out, PyramidOptions(progress=False))
    txt = tmp_path / "readme.jp2"
    txt.write_text("not a JPEG 2000 at all")
    with pytest.raises(InputError, match=r"readme\.jp2"):
        build_pyramid(txt, out, PyramidOptions(progress=False))
    unknown = tmp_path / "blob.xyz"
    unknown.write_bytes(np.random.default_rng(1).integers(0, 255, 5000, np.uint8).tobytes())
    with pytest.raises(InputError, match=r"blob\.xyz.*not an image"):
        build_pyramid(unknown, out, PyramidOptions(progress=False))
    with pytest.raises(InputError, match="tile format"):
        build_pyramid(txt, out, PyramidOptions(fmt="gif", progress=False))
    assert not out.exists()
    assert not out.parent.exists() or not list(out.parent.iterdir())


def test_truncated_file(tmp_path: Path) -> None:
    full = R.write_geotiff(tmp_path / "full.tif", R.texture(1024, 1024, 1), tiled=False)
    cut = tmp_path / "cut.tif"
    cut.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    out = tmp_path / "tiles" / "cut"
    with pytest.raises(InputError, match=r"cut\.tif.*(truncated|corrupt)"):
        build_pyramid(cut, out, PyramidOptions(progress=False))
    assert not out.exists() and not list(out.parent.iterdir())


def test_not_enough_disk_space(tmp_path: Path) -> None:
    src = R.write_geotiff(tmp_path / "big.tif", R.texture(300, 300, 3))
    out = tmp_path / "tiles" / "big"
    with pytest.raises(DiskSpaceError, match=r"big\.tif.*GiB.*free"):
        build_pyramid(src, out, PyramidOptions(progress=False, disk_free=lambda p: 10_000))
    assert not out.exists() and not list(out.parent.iterdir())
    build_pyramid(src, out, PyramidOptions(progress=False, disk_free=lambda p: 10 * 2**30))
    assert (out / "pyramid.json").exists()


def test_interrupt_leaves_no_pyramid(tmp_path: Path) -> None:
    src = R.write_geotiff(tmp_path / "img.tif", R.texture(1500, 1500, 1))
    out = tmp_path / "tiles" / "img"
    calls = []

    def stop(frac: float) -> None:
        calls.append(frac)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        build_pyramid(src, out, PyramidOptions(progress=False, on_progress=stop))
    assert calls
    assert not out.exists() and not list(out.parent.iterdir())


def test_rebuild_replaces_atomically_and_cleans_stale_temporaries(tmp_path: Path) -> None:
    src = R.write_geotiff(tmp_path / "img.tif", R.texture(100, 100, 1))
    out = tmp_path / "tiles" / "img"
    build_pyramid(src, out, PyramidOptions(fmt="png", progress=False))
    stale = out.parent / ".img.tmp-999999999-abcd"  # a build killed with -9
    (stale / "2").mkdir(parents=True)
    info = build_pyramid(src, out, PyramidOptions(fmt="jpeg", progress=False))
    assert info["format"] == "jpeg" and not stale.exists()
    assert sorted(p.name for p in out.parent.iterdir()) == ["img"]
    check_layout(out, info)


# -- project layers ----------------------------------------------------------------------------
def test_add_image_layer_defines_site_and_registers(tmp_path: Path) -> None:
    proj = Project(tmp_path / "data")
    src = R.write_geotiff(tmp_path / "HiRISE red.tif", R.texture(200, 300, 1), res=0.25)
    lay = add_image_layer(proj, src, progress=False)
    assert lay["id"] == "hirise-red" and lay["name"] == "HiRISE red" and lay["kind"] == "image"
    assert lay["source"] == str(src.absolute())
    site = proj.site
    assert site is not None
    e0, n0 = site.origin
    assert e0 == pytest.approx(R.E0 + 150 * 0.25, abs=1e-6)
    assert n0 == pytest.approx(R.N0 - 100 * 0.25, abs=1e-6)
    build = lay["info"]["build"]
    assert is_build_id(build) and build != LEGACY_BUILD
    assert json.loads((proj.tiles_dir / "hirise-red" / build / "pyramid.json").read_text()) \
        == lay["info"]
    assert sorted(p.name for p in (proj.tiles_dir / "hirise-red").iterdir()) == [build]
    assert not (proj.tiles_dir / "hirise-red" / build / "pending.json").exists()
    again = add_image_layer(proj, src, progress=False)
    assert again["id"] == "hirise-red-2" and again["position"] == 1
    assert proj.site == site
    # a DEM keeps its heights in its build folder
    dem = add_image_layer(proj, R.write_dem(tmp_path / "dem.tif"), kind="dem",
                          dem_style="colour", progress=False)
    kept = f"tiles/dem/{dem['info']['build']}/dem.tif"
    assert dem["info"]["dem"]["file"] == kept and (proj.root / kept).exists()
    remove_layer(proj, "dem")
    assert not (proj.root / kept).exists()
    assert not (proj.tiles_dir / "dem").exists()
    assert [x["id"] for x in proj.layers()] == ["hirise-red", "hirise-red-2"]
    with pytest.raises(NotFoundError):
        remove_layer(proj, "dem")


def test_first_image_without_crs_gets_default_site(tmp_path: Path) -> None:
    proj = Project(tmp_path / "data")
    src = R.write_geotiff(tmp_path / "plain.tif", R.texture(64, 64, 1), crs=None)
    with pytest.raises(InputError, match="--origin"):
        add_image_layer(proj, src, progress=False)
    assert proj.site is None and proj.layers() == []
    lay = add_image_layer(proj, src, pixel_size=2.0, origin=(-64.0, 64.0), progress=False)
    assert lay["info"]["extent"] == [-64.0, -64.0, 64.0, 64.0]
    site = proj.site
    assert site is not None and (site.lat0, site.lon0) == (0.0, 0.0)
    # a later georeferenced image is placed in this site
    crs = equirectangular_crs(site.body, 0.0).to_wkt()
    geo = R.write_geotiff(tmp_path / "geo.tif", R.texture(64, 64, 1), crs=crs, e0=0.0, n0=64.0,
                          res=2.0)
    lay2 = add_image_layer(proj, geo, progress=False)
    assert lay2["info"]["extent"] == pytest.approx([0.0, -64.0, 128.0, 64.0], abs=1e-3)


def test_replace_rebuilds_in_place_with_a_new_build(tmp_path: Path) -> None:
    proj = Project(tmp_path / "data")
    src = R.write_geotiff(tmp_path / "base.tif", R.texture(200, 300, 1), res=0.25)
    first = add_image_layer(proj, src, fmt="png", progress=False)
    proj.update_layer("base", opacity=0.5)
    v0 = proj.versions()["layers_version"]
    other = R.write_geotiff(tmp_path / "other.tif", R.texture(200, 300, 3), res=0.25)
    second = add_image_layer(proj, other, name="base", fmt="png", replace=True, progress=False)
    assert second["id"] == "base" and second["opacity"] == 0.5
    assert second["position"] == first["position"] and len(proj.layers()) == 1
    b0, b1 = first["info"]["build"], second["info"]["build"]
    assert b0 != b1 and second["info"]["bands"] == 4 and second["source"] == str(other)
    assert sorted(p.name for p in (proj.tiles_dir / "base").iterdir()) == [b1]
    assert proj.versions()["layers_version"] > v0
    with pytest.raises(InputError, match="cannot replace"):
        add_image_layer(proj, R.write_dem(tmp_path / "base.tif"), kind="dem", replace=True,
                        progress=False)
    assert proj.layer("base")["info"]["build"] == b1
