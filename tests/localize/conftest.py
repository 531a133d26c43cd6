"""A small project to localize: a textured basemap GeoTIFF, a straight traverse whose reported
positions are off, and Navcam overhead images rendered from the basemap at the true poses
(shifted and rotated), one of them over featureless ground."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import rasterio
from affine import Affine
from scipy import ndimage

from rovermap.body import SiteFrame
from rovermap.localize.register import Window
from rovermap.models import Traverse
from rovermap.project import Project

CELL = 0.25
SIDE = 480  # 120 m basemap centred on the site origin
OV_CELL = 0.05
TRUE_XY = np.array([[-30.0, 0.0], [-15.0, 0.0], [0.0, 0.0], [15.0, 0.0], [30.0, 0.0]])
OFFSETS = {1: (2.3, -1.6), 2: (-3.1, 2.2), 4: (1.4, 4.0)}
ERRORS = {1: 2.5, 2: -4.0, 4: 0.0}  # mosaic heading error (degrees clockwise)
FLAT = 4  # this location's ground has no features


@dataclass
class Site:
    root: Path
    true_xy: np.ndarray
    reported_xy: np.ndarray
    errors: dict[int, float]


def _texture(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(ground, basemap): the basemap adds the camera's own noise on the flat ground."""
    img = ndimage.gaussian_filter(rng.random((SIDE, SIDE)), 1.2) * 400.0
    yy, xx = np.mgrid[0:SIDE, 0:SIDE]
    for _ in range(250):  # rocks: bright blobs
        cy, cx = rng.uniform(0, SIDE, 2)
        img += 60.0 * np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * rng.uniform(0.8, 3) ** 2))
    img -= img.min()
    img = img / img.max() * 200.0 + 20.0
    # featureless ground around x = 30 m: flat with faint noise
    cols = (np.arange(SIDE) + 0.5) * CELL - SIDE * CELL / 2
    flat = np.abs(cols - 30.0) < 16.5
    img[:, flat] = 120.0
    base = img.copy()
    base[:, flat] += rng.normal(0, 2.0, (SIDE, int(flat.sum())))
    return img, base


def _overhead(win: Window, centre: np.ndarray, err: float, rng: np.random.Generator
              ) -> np.ndarray:
    n = int(30.0 / OV_CELL)
    off = (np.arange(n) + 0.5 - n / 2) * OV_CELL
    qx, qy = np.meshgrid(off, -off)
    a = np.radians(err)
    # the pixel at q shows the ground at R(-err) q (the cloud was turned by err)
    px = qx * np.cos(a) - qy * np.sin(a)
    py = qx * np.sin(a) + qy * np.cos(a)
    v = win.sample(centre[0] + px, centre[1] + py) + rng.normal(0, 2.0, qx.shape)
    r = np.hypot(qx, qy)
    az = np.degrees(np.arctan2(qx, qy)) % 360
    ok = np.isfinite(v) & (r > 1.0) & (r < 14.0) & ~((az > 170) & (az < 190))
    img = np.zeros((n, n, 2), np.uint8)
    img[..., 0] = np.clip(np.nan_to_num(v), 0, 255).astype(np.uint8)
    img[..., 1] = np.where(ok, 255, 0)
    return img


def build_site(root: Path) -> Site:
    from rovermap.navcam.products import write_overhead_tif

    rng = np.random.default_rng(5)
    project = Project(root)
    site = SiteFrame.from_reference(-1.95, 354.47)
    project.set_site(site, name="test")
    ground, img = _texture(rng)
    half = SIDE * CELL / 2
    e0, n0 = site.to_projected(-half, half)
    src = root / "imports" / "base.tif"
    with rasterio.open(src, "w", driver="GTiff", width=SIDE, height=SIDE, count=1,
                       dtype="uint8", crs=site.crs_wkt,
                       transform=Affine(CELL, 0, float(e0), 0, -CELL, float(n0))) as ds:
        ds.write(np.round(img).astype(np.uint8)[None])
    project.add_layer("base", "Base", "image", {}, source=str(src))
    win = Window(ground, CELL, -half, half)
    rep = TRUE_XY.copy()
    for p, d in OFFSETS.items():
        rep[p] += d
    project.set_traverse(Traverse.from_xy(rep, heading=np.full(len(rep), 90.0)))
    for p, err in ERRORS.items():
        ov = _overhead(win, TRUE_XY[p], err, rng)
        write_overhead_tif(root / "navcam" / str(p) / "overhead.tif", ov, site,
                           float(rep[p, 0]), float(rep[p, 1]), cell_m=OV_CELL)
        project.add_mosaic(p, f"mosaic-{p}", f"navcam/{p}/dem.tif", {})
    project.close()
    return Site(root, TRUE_XY, rep, dict(ERRORS))


@pytest.fixture(scope="session")
def site(tmp_path_factory: pytest.TempPathFactory) -> Site:
    """Built once; tests that only read it share it."""
    return build_site(tmp_path_factory.mktemp("localize") / "data")


@pytest.fixture()
def fresh_site(site: Site, tmp_path: Path) -> Site:
    """A private copy of :func:`site` for a test that writes to it."""
    root = tmp_path / "data"
    shutil.copytree(site.root, root)
    return Site(root, site.true_xy, site.reported_xy, dict(site.errors))
