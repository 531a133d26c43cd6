"""A first map in a minute: the preview basemap, its replacement by the full one, progress."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import rasterio

from rovermap.body import SiteFrame
from rovermap.demo.site import (
    DEMO_LAT,
    DEMO_LON,
    PIXEL_M,
    PROGRESS_KEY,
    build_demo,
    write_basemap,
    write_preview,
)
from rovermap.demo.terrain import LATTICE_M, Terrain

HAVE_PYRAMID = importlib.util.find_spec("rovermap.pyramid") is not None


def test_grid_path_matches_nodes(terrain: Terrain) -> None:
    """The separable evaluation on a sparse grid (DEM, preview) is the scattered one."""
    xs = np.arange(-300.0, 300.0, 1.0) + 0.37
    ys = np.arange(200.0, -200.0, -1.0) - 0.21
    gx, gy = np.meshgrid(xs, ys)
    x, y = gx.ravel(), gy.ravel()
    got = terrain._smooth_channels(x, y)  # sparse points: the grid path
    u, v = x / LATTICE_M, y / LATTICE_M
    iu, iv = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    n = x.size
    q = terrain._ch.nodes(np.concatenate([iu, iu + 1, iu, iu + 1]),
                          np.concatenate([iv, iv, iv + 1, iv + 1]))
    a00, a10, a01, a11 = q[:n], q[n:2 * n], q[2 * n:3 * n], q[3 * n:]
    fu, fv = (u - iu)[:, None], (v - iv)[:, None]
    want = ((a00 + (a10 - a00) * fu) * (1 - fv) + (a01 + (a11 - a01) * fu) * fv).T
    assert np.allclose(got, want, rtol=0, atol=1e-12)


def test_preview_is_the_basemap_coarsely(tmp_path: Path) -> None:
    site = SiteFrame.from_reference(DEMO_LAT, DEMO_LON)
    t = Terrain(2, 512 * PIXEL_M)
    full = write_basemap(t, site, tmp_path / "b.tif", 512, progress=False)
    quick = write_preview(t, site, tmp_path / "p.tif", 512, progress=False)
    with rasterio.open(full) as a, rasterio.open(quick) as b:
        assert (a.width, a.height, a.transform, a.crs) == (b.width, b.height, b.transform,
                                                            b.crs)
        fa, fb = a.read(1).astype(float), b.read(1).astype(float)
    # the same picture at 1 m: compare 4 x 4 block means
    ma = fa.reshape(128, 4, 128, 4).mean(axis=(1, 3))
    mb = fb.reshape(128, 4, 128, 4).mean(axis=(1, 3))
    assert np.corrcoef(ma.ravel(), mb.ravel())[0, 1] > 0.8
    assert abs(ma.mean() - mb.mean()) < 8


@pytest.mark.slow
@pytest.mark.skipif(not HAVE_PYRAMID, reason="rovermap.pyramid is not available")
@pytest.mark.filterwarnings("ignore:Use `@` matmul:PendingDeprecationWarning")
def test_preview_then_full(tmp_path: Path) -> None:
    root = tmp_path / "d"
    p = build_demo(root, size=256, seed=1, progress=False, navcam=False, preview=True)
    meta = p.get_meta("demo")
    assert meta["basemap_build"] == "preview" and not meta["steps"].get("pyramid")
    assert (root / "demo" / "preview.tif").exists()
    assert not (root / "demo" / "basemap.tif").exists()
    assert p.get_meta(PROGRESS_KEY)["stage"] == "pending"
    assert p.traverse() is not None  # the map is ready to serve
    assert "dem" not in meta["layers"]  # the DEM comes with the full build
    lid = meta["layers"]["basemap"]
    before = p.layer(lid)
    v = p.versions()["layers_version"]
    p.close()

    p = build_demo(root, size=256, seed=1, progress=False, navcam=False)
    meta = p.get_meta("demo")
    assert meta["basemap_build"] == "full" and meta["steps"]["pyramid"]
    assert meta["layers"]["basemap"] == lid
    after = p.layer(lid)
    assert after["info"]["build"] != before["info"]["build"]  # a new build, same layer
    assert after["position"] == before["position"]
    assert p.layer(meta["layers"]["dem"])["position"] < after["position"]  # DEM below
    assert p.versions()["layers_version"] > v
    assert not (root / "demo" / "preview.tif").exists()
    assert p.get_meta(PROGRESS_KEY)["stage"] == "done"
    # the full basemap is the ground truth, whatever came first
    site = p.require_site()
    ref = write_basemap(Terrain(1, 256 * PIXEL_M), site, tmp_path / "ref.tif", 256,
                        progress=False)
    with rasterio.open(ref) as a, rasterio.open(root / "demo" / "basemap.tif") as b:
        assert np.array_equal(a.read(1), b.read(1))
    p.close()
