"""The demo's parallel and single-pass paths give the same outputs as the serial ones."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import rasterio

from rovermap.body import SiteFrame
from rovermap.demo import terrain as terrain_module
from rovermap.demo.site import (
    DEMO_LAT,
    DEMO_LON,
    PIXEL_M,
    build_demo,
    build_navcam,
    cpu_seconds,
    truth,
    write_basemap,
)
from rovermap.demo.terrain import Terrain, set_threads
from rovermap.navcam.synth import RINGS, _all_azimuths, _samples, _TerrainGrids, ring_cells
from rovermap.project import Project

AFFINE_WARNING = "ignore:.*(Affine|affine).*:DeprecationWarning"
HAVE_NAVCAM = (importlib.util.find_spec("rovermap.pyramid") is not None
               and importlib.util.find_spec("rovermap.navcam.products") is not None)


def test_basemap_in_two_worker_processes_is_the_same_file(tmp_path: Path) -> None:
    site = SiteFrame.from_reference(DEMO_LAT, DEMO_LON)
    t = Terrain(3, 1280 * PIXEL_M)
    one = write_basemap(t, site, tmp_path / "one.tif", 1280, progress=False)  # 4 blocks
    seen: list[tuple[int, int]] = []
    two = write_basemap(t, site, tmp_path / "two.tif", 1280, progress=False, workers=2,
                        on_progress=lambda d, n: seen.append((d, n)))
    with rasterio.open(one) as a, rasterio.open(two) as b:
        np.testing.assert_array_equal(a.read(), b.read())
        assert a.profile == b.profile
    assert seen == [(1, 4), (2, 4), (3, 4), (4, 4)]


def test_terrain_threads_do_not_change_values() -> None:
    t = Terrain(0, 512.0)
    gx, gy = np.meshgrid(np.arange(-400, 400) * 0.01, np.arange(-400, 400) * 0.01)  # 640 k
    before = terrain_module._WORKERS
    try:
        set_threads(1)
        h1, a1 = t.sample(gx, gy)
        set_threads(2)
        h2, a2 = t.sample(gx, gy)
    finally:
        set_threads(before)
    np.testing.assert_array_equal(h1, h2)
    np.testing.assert_array_equal(a1, a2)


@pytest.mark.parametrize("azimuth", [None, (-45.0, 45.0), (150.0, 170.0), (300.0, 400.0)])
def test_terrain_grids_evaluate_every_cell_a_read_touches(azimuth: tuple[float, float] | None
                                                          ) -> None:
    """The masked grids (ring_cells) read as the full bounding-box grids would, everywhere a
    point of the panorama can be: any distance within range, any column azimuth."""
    calls: list[int] = []

    def sample(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        calls.append(np.size(x))
        return np.sin(0.7 * x) + np.cos(0.5 * y), 0.5 + 0.1 * np.sin(0.3 * x + 0.2 * y)

    heading = 37.0
    a0, a1 = (0.0, 360.0) if azimuth is None else azimuth
    span = min(a1 - a0, 360.0)
    centres = a0 + 22.5 + np.arange(max(1, int(np.ceil(max(span - 45, 0) / 36)) + 1)) * 36 \
        if span > 45 else np.array([a0 + span / 2])
    az = np.radians(heading + _all_azimuths(centres, 64, a0, span))
    s = _samples(20.0)
    grids = _TerrainGrids(sample, (5.0, -3.0), s, az, 20.0)
    rng = np.random.default_rng(1)
    pick = rng.choice(az.size, 20000)
    d = rng.uniform(0.0, 20.0, pick.size)
    x, y = 5.0 + np.sin(az[pick]) * d, -3.0 + np.cos(az[pick]) * d
    want_h, want_a = sample(x, y)
    # bilinear on the true function: close, and never reading an unevaluated (0) cell
    np.testing.assert_allclose(grids.height(x, y), want_h, atol=2e-3)
    np.testing.assert_allclose(grids.albedo(x, y), want_a, atol=2e-3)
    assert sum(calls) < sum(g[3].size for g in grids.grids)  # fewer cells than the boxes
    # the march samples too
    xs = 5.0 + s[None, :] * np.sin(az[:50, None])
    ys = -3.0 + s[None, :] * np.cos(az[:50, None])
    np.testing.assert_allclose(grids.march_heights(xs, ys, s), sample(xs, ys)[0], atol=2e-3)


def test_ring_cells_covers_the_bilinear_corners() -> None:
    rng = np.random.default_rng(2)
    for (_, cell), (inner, outer), sector in (
            (RINGS[0], (0.0, 2.5), None), (RINGS[1], (2.5, 6.0), (1.0, 0.7)),
            (RINGS[3], (12.0, 21.0), (5.9, 1.2))):
        cx = (np.arange(-int(outer / cell) - 3, int(outer / cell) + 4) * cell).astype(np.float64)
        cy = cx[::-1].copy()
        need = ring_cells(cx, cy, inner, outer, cell, sector)
        d = rng.uniform(inner, outer, 5000)
        lo, w = sector if sector is not None else (0.0, 2 * np.pi)
        th = lo + rng.uniform(0.0, w, d.size)
        px, py = np.sin(th) * d, np.cos(th) * d
        c = np.floor((px - cx[0]) / cell).astype(int)
        r = np.floor((cy[0] - py) / cell).astype(int)
        for dr in (0, 1):
            for dc in (0, 1):
                assert need[r + dr, c + dc].all()


@pytest.mark.slow
@pytest.mark.skipif(not HAVE_NAVCAM, reason="rovermap.pyramid / rovermap.navcam missing")
@pytest.mark.filterwarnings(AFFINE_WARNING)
def test_navcam_pool_builds_the_chosen_points_like_one_process(tmp_path: Path) -> None:
    """Two worker processes (single-threaded, clouds not read back) build the same products
    as the serial path, only the ``points`` asked for, and count their CPU."""
    build_demo(tmp_path / "a", size=512, seed=0, progress=False, navcam=False).close()
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    serial, pooled = Project(tmp_path / "a"), Project(tmp_path / "b")
    t = Terrain(0, 512 * PIXEL_M)
    nav = truth(tmp_path / "a")["navcam_idx"]
    pts = [int(nav[0]), int(nav[-1])]
    assert build_navcam(serial, t, truth(tmp_path / "a"), progress=False, size_px=96,
                        workers=1, points=pts) == 2
    c0 = cpu_seconds()
    assert build_navcam(pooled, t, truth(tmp_path / "b"), progress=False, size_px=96,
                        workers=2, points=pts) == 2
    assert cpu_seconds() > c0  # the workers' CPU is counted once they end
    assert sorted(m["point"] for m in pooled.mosaics()) == sorted(pts)
    for i in pts:
        for f in ("dem.tif", "overhead.tif"):
            with rasterio.open(tmp_path / "a" / "navcam" / str(i) / f) as a, \
                    rasterio.open(tmp_path / "b" / "navcam" / str(i) / f) as b:
                np.testing.assert_array_equal(a.read(), b.read())
        pa = json.loads((tmp_path / "a" / "navcam" / str(i) / "product.json").read_text())
        pb = json.loads((tmp_path / "b" / "navcam" / str(i) / "product.json").read_text())
        assert (pa["points"], pa["valid_cells"], pa["z_range"]) == \
            (pb["points"], pb["valid_cells"], pb["z_range"])
    # resumable: done locations are skipped, the rest of the traverse is untouched
    assert build_navcam(pooled, t, truth(tmp_path / "b"), progress=False, size_px=96,
                        workers=2, points=pts) == 2
    assert len(pooled.mosaics()) == 2
    serial.close()
    pooled.close()
