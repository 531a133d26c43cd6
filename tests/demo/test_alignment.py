"""The demo's point (paper II): a Navcam mosaic drawn at its reported position misses the
basemap's features; moved to the true position it matches them.

Each Navcam location's overhead image (``DATA/navcam/<P>/overhead.tif``: grey + alpha, 1 cm,
built at the *reported* position from a cloud synthesised at the *true* one) is averaged down
to the basemap's 0.25 m and compared, by normalised cross-correlation over its valid pixels,
with the basemap (``DATA/demo/basemap.tif``, hillshade x albedo) sampled under it when it is
placed at the reported and at the true position.  The overhead intensity comes from the
terrain's albedo, which dominates the basemap at 0.25 m, so the plain intensities correlate
(~0.6-0.75 at the truth, ~0 at the reported position); no hillshade of the Navcam DEM is
needed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow

LOCATIONS = 3
"""Navcam locations built (``build_demo(navcam=...)``): ~10-15 s each on 2 cores."""


def demo_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The 1024 px demo with its first LOCATIONS Navcam mosaics, built once per session
    (``build_demo`` skips what is already built; tests/browser/test_mosaics.py shares it)."""
    from rovermap.demo.site import build_demo

    root = tmp_path_factory.getbasetemp() / "demo-navcam" / "data"
    root.parent.mkdir(parents=True, exist_ok=True)
    build_demo(root, size=1024, seed=0, progress=False, navcam=LOCATIONS).close()
    return root


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return demo_root(tmp_path_factory)


def _blocks(a: np.ndarray, valid: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """k x k block means of the valid pixels; a block is valid when half its pixels are."""
    h, w = a.shape[0] // k, a.shape[1] // k
    a = a[:h * k, :w * k].reshape(h, k, w, k)
    v = valid[:h * k, :w * k].reshape(h, k, w, k)
    n = v.sum((1, 3))
    return (a * v).sum((1, 3)) / np.maximum(n, 1), n >= k * k / 2


def _ncc(a: np.ndarray, b: np.ndarray) -> float:
    a = a - a.mean()
    b = b - b.mean()
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))


def test_mosaics_match_the_basemap_at_the_true_position(demo: Path) -> None:
    import rasterio
    from scipy import ndimage

    from rovermap.demo import truth

    t = truth(demo)
    with rasterio.open(demo / "demo" / "basemap.tif") as r:
        base = r.read(1).astype(np.float64)
        bt = r.transform
    cell = bt.a
    points = [int(p) for p in t["navcam_idx"][:LOCATIONS]]
    assert points
    for p in points:
        with rasterio.open(demo / "navcam" / str(p) / "overhead.tif") as r:
            grey = r.read(1).astype(np.float64)
            valid = r.read(2) > 0
            ot = r.transform
        k = round(cell / ot.a)
        small, ok = _blocks(grey, valid, k)
        assert ok.sum() > 100, f"location {p}: too few valid pixels"
        e = ot.c + (np.arange(small.shape[1]) + 0.5) * cell
        n = ot.f - (np.arange(small.shape[0]) + 0.5) * cell
        off = t["true_xy"][p] - t["reported_xy"][p]

        def score(dx: float, dy: float, e: np.ndarray = e, n: np.ndarray = n,
                  small: np.ndarray = small, ok: np.ndarray = ok) -> float:
            cols = (e + dx - bt.c) / bt.a - 0.5
            rows = (n + dy - bt.f) / bt.e - 0.5
            cc, rr = np.meshgrid(cols, rows)
            cut = ndimage.map_coordinates(base, [rr, cc], order=1)
            return _ncc(small[ok], cut[ok])

        at_reported, at_true = score(0.0, 0.0), score(*off)
        assert np.hypot(*off) > 0.5, f"location {p}: reported is already right"
        assert at_true > 0.4, (p, at_true)
        assert at_true > at_reported + 0.3, (p, at_reported, at_true)
        # and the truth is where the correlation peaks (within 0.5 m on a 0.25 m search grid)
        steps = np.arange(-3.0, 3.01, 0.25)
        grid = np.array([[score(dx, dy) for dx in steps] for dy in steps])
        iy, ix = np.unravel_index(np.argmax(grid), grid.shape)
        best = np.array([steps[ix], steps[iy]])
        assert np.hypot(*(best - off)) <= 0.5, (p, best, off)
