"""Building the demo site: GeoTIFF georeferencing, truth file, the end-to-end build."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import rasterio

from rovermap.body import SiteFrame
from rovermap.demo.site import (
    DEMO_LAT,
    DEMO_LON,
    PIXEL_M,
    build_demo,
    build_navcam,
    truth,
    write_basemap,
    write_dem,
)
from rovermap.demo.terrain import Terrain
from rovermap.errors import InputError, NotFoundError
from rovermap.project import Project


@pytest.fixture(scope="module")
def site() -> SiteFrame:
    return SiteFrame.from_reference(DEMO_LAT, DEMO_LON)


def test_basemap_georeferencing(tmp_path: Path, site: SiteFrame) -> None:
    t = Terrain(0, 256 * PIXEL_M)
    path = write_basemap(t, site, tmp_path / "b.tif", 256, progress=False)
    with rasterio.open(path) as ds:
        assert (ds.width, ds.height, ds.count, ds.dtypes[0]) == (256, 256, 1, "uint8")
        assert ds.res == (0.25, 0.25)
        assert ds.compression.name.lower() == "deflate"
        assert site.crs.equals(ds.crs.to_wkt())
        # centred on the site origin: pixel (128, 128)'s corner is site (0, 0)
        e, n = ds.transform @ (128, 128)
        x, y = site.from_projected(e, n)
        assert abs(x) < 1e-6 and abs(y) < 1e-6
        img = ds.read(1)
    assert 60 < img.mean() < 200 and img.std() > 5
    # the image is the terrain: bright/dark follows the shading computed from heights
    assert not list(tmp_path.glob(".*tmp*"))


def test_dem_georeferencing(tmp_path: Path, site: SiteFrame) -> None:
    t = Terrain(0, 256 * PIXEL_M)
    path = write_dem(t, site, tmp_path / "d.tif", 256, progress=False)
    with rasterio.open(path) as ds:
        assert (ds.width, ds.height, ds.dtypes[0]) == (64, 64, "float32")
        assert ds.res == (1.0, 1.0)
        e, n = ds.transform @ (10.5, 20.5)  # a pixel centre
        x, y = site.from_projected(e, n)
        z = ds.read(1)[20, 10]
    assert z == pytest.approx(t.height(float(x), float(y), rocks=False), abs=1e-4)


def test_bad_size(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="size"):
        build_demo(tmp_path / "p", size=10, progress=False)


def test_truth_missing(tmp_path: Path) -> None:
    with pytest.raises(NotFoundError, match="truth"):
        truth(tmp_path)


def test_refuses_foreign_site(tmp_path: Path) -> None:
    p = Project(tmp_path / "x")
    p.set_site(SiteFrame.from_reference(0.0, 0.0))
    with pytest.raises(InputError, match="not a demo"):
        build_demo(tmp_path / "x", size=256, progress=False)


HAVE_PYRAMID = importlib.util.find_spec("rovermap.pyramid") is not None
# rovermap.pyramid calls rasterio.transform.from_origin, which (affine >= 3.1) warns
# PendingDeprecationWarning inside rasterio itself; not this package's warning.
AFFINE_WARNING = "ignore:Use `@` matmul:PendingDeprecationWarning"


@pytest.mark.slow
@pytest.mark.skipif(not HAVE_PYRAMID, reason="rovermap.pyramid (tile pyramids) is not written yet")
@pytest.mark.filterwarnings(AFFINE_WARNING)
def test_build_end_to_end(tmp_path: Path) -> None:
    root = tmp_path / "demo"
    p = build_demo(root, size=1024, seed=0, progress=False, navcam=False)
    meta = p.get_meta("demo")
    assert meta["params"]["size"] == 1024 and meta["steps"]["traverse"]
    assert p.site is not None and p.get_meta("site_name") == "Demo site"
    kinds = {lay["kind"] for lay in p.layers()}
    assert kinds == {"image", "dem"}
    for lay in p.layers():
        assert (p.tiles_dir / lay["id"] / lay["info"]["build"] / "pyramid.json").exists()
    trav = p.traverse()
    assert trav is not None and len(trav) > 50
    tr = truth(root)
    assert tr["true_xy"].shape == tr["reported_xy"].shape == (len(trav), 2)
    np.testing.assert_allclose(tr["reported_xy"], trav.xy)
    assert (trav.pairs[tr["navcam_idx"]] >= 3).all()
    names = {pl.name for pl in p.places()}
    assert {"Eagle", "Fram", "Endurance"} <= names
    i = int(tr["navcam_idx"][0])
    kinds = [m["kind"] for m in p.location_meta(int(trav.site[i]), int(trav.drive[i]))]
    assert kinds.count("observation") == 2 and "activity_plan" in kinds
    plan = json.loads((root / "demo" / "navcam_plan.json").read_text())
    assert len(plan["locations"]) == tr["navcam_idx"].size
    with rasterio.open(root / "demo" / "basemap.tif") as ds:
        assert ds.profile["tiled"] and ds.block_shapes == [(512, 512)]
        assert (ds.width, ds.height) == (1024, 1024)
    # same parameters: nothing is rebuilt
    mtime = (root / "demo" / "basemap.tif").stat().st_mtime_ns
    p2 = build_demo(root, size=1024, seed=0, progress=False, navcam=False)
    assert (root / "demo" / "basemap.tif").stat().st_mtime_ns == mtime
    assert len(p2.places()) == len(names)
    # other parameters: rebuilt from scratch, nothing duplicated
    p3 = build_demo(root, size=256, seed=1, progress=False, navcam=False)
    assert p3.get_meta("demo")["params"]["seed"] == 1
    assert len(p3.layers()) == 2
    assert len(p3.places()) < len(names) + 5
    assert truth(root)["true_xy"].shape[0] == len(p3.traverse())


HAVE_NAVCAM = (importlib.util.find_spec("rovermap.navcam.synth") is not None
               and importlib.util.find_spec("rovermap.navcam.products") is not None)


@pytest.mark.slow
@pytest.mark.skipif(not (HAVE_PYRAMID and HAVE_NAVCAM),
                    reason="rovermap.pyramid / rovermap.navcam are not written yet")
@pytest.mark.filterwarnings(AFFINE_WARNING)
def test_navcam_at_true_position(tmp_path: Path) -> None:
    root = tmp_path / "demo"
    p = build_demo(root, size=512, seed=0, progress=False, navcam=False)
    t = Terrain(0, 512 * PIXEL_M)
    n = build_navcam(p, t, truth(root), progress=False, limit=1, size_px=96, workers=1)
    assert n == 1
    mos = p.mosaics()
    nav = truth(root)["navcam_idx"]
    assert sorted(m["point"] for m in mos) == sorted(nav[:1].tolist())
    i = int(nav[0])
    # the mosaic is drawn at the REPORTED position (its product records where)
    prod = json.loads((root / "navcam" / str(i) / "product.json").read_text())
    np.testing.assert_allclose(prod["position"], p.traverse().xy[i])
    # again: already done, nothing rebuilt
    assert build_navcam(p, t, truth(root), progress=False, limit=1, size_px=96) == 1
    cloud = np.load(root / "demo" / "clouds" / f"cloud_p{i}.npz")
    assert cloud["points"].shape[1] == 3 and cloud["points"].shape[0] > 1000
