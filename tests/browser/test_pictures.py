"""Pictures of the map compared with what they must be (STYLE.md 14: OpenLayers'
``test/rendering/cases/*/expected.png``).

* Against committed expected images (``tests/browser/expected/<name>.png``, the map area at a
  quarter of its size): the basemap of the whole site, and the three synthetic mosaics at 50 %
  and 100 % (each with every other layer hidden, controls too).  A picture passes when at most
  ``MAX_FRACTION`` of its pixels differ by more than ``TOLERANCE`` in some channel; a failing
  one is saved beside the screenshots as ``<name>-actual.png`` and ``<name>-diff.png``.  After a
  change meant to alter a picture, rewrite the expected images with
  ``ROVERMAP_UPDATE_PICTURES=1 pytest tests/browser/test_pictures.py`` and look at them.
* Two renderings that must match: the mosaics before a correction, and after that correction
  and its undo (new plans, composites remade from scratch).
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

pytestmark = pytest.mark.browser

HERE = Path(__file__).resolve().parent
EXPECTED = HERE / "expected"
SCREENSHOTS = HERE / "screenshots"
UPDATE = os.environ.get("ROVERMAP_UPDATE_PICTURES") == "1"
SCALE = 4
"""Pictures are compared at a quarter of the map's size (box-filtered: no 1 px jitter)."""
TOLERANCE = 16
MAX_FRACTION = 0.01

HIDE_CONTROLS = ".ol-control, .ol-overviewmap, .ol-scale-line, .ol-attribution " \
                "{ visibility: hidden !important; }"


def differing(a: np.ndarray, b: np.ndarray, tolerance: int = TOLERANCE) -> np.ndarray:
    """Mask of the pixels of two RGB pictures that differ by more than ``tolerance`` in some
    channel."""
    return np.abs(a.astype(np.int16) - b.astype(np.int16)).max(-1) > tolerance


def picture(mp: Any) -> np.ndarray:
    """The map area (controls hidden) once everything is drawn, at 1 / SCALE, RGB uint8."""
    mp.page.add_style_tag(content=HIDE_CONTROLS)
    mp.settle(150)
    mp.settle()
    img = Image.open(io.BytesIO(mp.page.locator("#map").screenshot())).convert("RGB")
    small = img.resize((img.width // SCALE, img.height // SCALE), Image.Resampling.BOX)
    return np.asarray(small)


def check_expected(name: str, got: np.ndarray) -> None:
    """Compare ``got`` with ``expected/<name>.png`` (or write it, ROVERMAP_UPDATE_PICTURES=1)."""
    path = EXPECTED / f"{name}.png"
    if UPDATE:
        EXPECTED.mkdir(exist_ok=True)
        Image.fromarray(got).save(path, optimize=True)
        return
    assert path.exists(), (f"{path} is missing: run with ROVERMAP_UPDATE_PICTURES=1 to make "
                           "it, look at it, and commit it")
    want = np.asarray(Image.open(path).convert("RGB"))
    assert got.shape == want.shape, (name, got.shape, want.shape)
    bad = differing(got, want)
    frac = float(bad.mean())
    if frac > MAX_FRACTION:
        SCREENSHOTS.mkdir(exist_ok=True)
        Image.fromarray(got).save(SCREENSHOTS / f"{name}-actual.png")
        diff = want.copy()
        diff[bad] = (255, 0, 0)
        Image.fromarray(diff).save(SCREENSHOTS / f"{name}-diff.png")
    assert frac <= MAX_FRACTION, (f"{name}: {frac:.2%} of pixels differ from {path} (see "
                                  f"{SCREENSHOTS / (name + '-diff.png')})")


def only(mp: Any, kind: str) -> None:
    """Hide every map layer but the basemaps (``kind='basemap'``) or the mosaics."""
    mp.js("(rm.map.getAllLayers().forEach(l => l.setVisible(arg === 'basemap' ? "
          "[...rm.byId.values()].includes(l) : l.get('kind') === 'mosaics')), true)", kind)


def mosaic_view(mp: Any, api: Any) -> list[float]:
    """The middle of the three synthetic mosaics' locations (all three in view at 50 %)."""
    points = sorted(m["point"] for m in api.get("/api/mosaics").json())
    xy = np.array([mp.js("rm.traverse.position(arg)", p) for p in points])
    return xy.mean(0).tolist()


def test_differing_counts_only_real_differences():
    a = np.zeros((4, 4, 3), np.uint8)
    b = a.copy()
    b[0, 0] = (0, 0, TOLERANCE)
    b[1, 1] = (0, TOLERANCE + 1, 0)
    assert differing(a, b).sum() == 1


def test_basemap_picture(new_map_page):
    mp = new_map_page()
    only(mp, "basemap")
    mp.js("(rm.view.fit(rm.extent), true)")
    check_expected("basemap-site", picture(mp))


@pytest.mark.parametrize("percent", [50, 100])
def test_mosaics_picture(new_map_page, api, percent):
    mp = new_map_page()
    only(mp, "mosaics")
    mp.set_view(mosaic_view(mp, api), percent)
    got = picture(mp)
    assert (got.max(-1) > 0).mean() > 0.005, "the mosaics are drawn"
    check_expected(f"mosaics-{percent}", got)


def test_mosaics_after_a_correction_and_its_undo_are_as_before(new_map_page, api):
    mp = new_map_page()
    only(mp, "mosaics")
    mp.set_view(mosaic_view(mp, api), 100)
    before = picture(mp)
    point = min(m["point"] for m in api.get("/api/mosaics").json())
    x, y = mp.js("rm.traverse.position(arg)", point)
    version = mp.js("rm.sync.version")
    r = api.post("/api/corrections", json={"point": point, "x": x + 6, "y": y - 4,
                                           "base_version": version})
    assert r.status_code == 200, r.text
    mp.page.wait_for_function(f"() => window.rovermap.sync.version >= {version + 1}")
    moved = picture(mp)
    assert differing(moved, before).mean() > 0.005, "the correction moved a mosaic"
    r = api.post("/api/undo", json={"base_version": version + 1})
    assert r.status_code == 200, r.text
    mp.page.wait_for_function(f"() => window.rovermap.sync.version >= {version + 2}")
    again = picture(mp)
    frac = float(differing(again, before).mean())
    assert frac <= 0.001, frac
