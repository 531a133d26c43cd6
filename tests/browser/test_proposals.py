"""Localization proposals in the page (issue 13): a location's details -> "Suggest position"
-> the ghost and arrow on the map -> Accept -> an automatic correction in the log by the
accepting account -> undo reverts it; a second page follows through the change stream
(``proposals_version``).

Runs on its own copy of the browser project and its own server (it writes corrections), with a
Navcam overhead image rendered from the basemap at a known true position for one location.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tests.conftest import running_server

from rovermap import corrections
from rovermap.localize import run
from rovermap.navcam.products import write_overhead_tif
from rovermap.project import Project

from .conftest import REPO, VIEWPORT, MapPage

pytestmark = pytest.mark.browser

OFFSET = (1.6, -1.1)  # the truth, from where the location is drawn (metres)
OV_CELL = 0.05


def _overhead(win: Any, centre: tuple[float, float]) -> np.ndarray:
    """A grey+alpha overhead image of the basemap around ``centre`` (a 14 m disc, a hole
    under the rover), 0.05 m cells."""
    n = int(30.0 / OV_CELL)
    off = (np.arange(n) + 0.5 - n / 2) * OV_CELL
    qx, qy = np.meshgrid(off, -off)
    v = win.sample(centre[0] + qx, centre[1] + qy)
    r = np.hypot(qx, qy)
    ok = np.isfinite(v) & (r > 1.0) & (r < 14.0)
    img = np.zeros((n, n, 2), np.uint8)
    img[..., 0] = np.clip(np.nan_to_num(v), 0, 255).astype(np.uint8)
    img[..., 1] = np.where(ok, 255, 0)
    return img


@pytest.fixture(scope="module")
def localizable(project_dir: Path, tmp_path_factory: pytest.TempPathFactory
                ) -> Iterator[tuple[str, int, tuple[float, float]]]:
    """(server URL, the location, its true position) on a private copy of the project."""
    root = tmp_path_factory.mktemp("proposals") / "data"
    shutil.copytree(project_dir, root)
    p = Project(root, create=False)
    try:
        point = int(p.mosaics()[0]["point"])
        pos, _ = corrections.current_positions(p)
        x0, y0 = float(pos[point][0]), float(pos[point][1])
        truth = (x0 + OFFSET[0], y0 + OFFSET[1])
        layer = run.basemap_layer(p)
        site = p.require_site()
        win = run.read_window(layer["source"], site, truth, 17.0)
        write_overhead_tif(root / "navcam" / str(point) / "overhead.tif",
                           _overhead(win, truth), site, x0, y0, cell_m=OV_CELL)
    finally:
        p.close()
    with running_server(root, env={"ROVERMAP_WEB_DIR": str(REPO / "web")}) as url:
        yield url, point, truth


@pytest.fixture
def pages(browser: Any, localizable: tuple[str, int, tuple[float, float]]
          ) -> Iterator[list[MapPage]]:
    url = localizable[0]
    ctx = browser.new_context(viewport=VIEWPORT)
    mps = [MapPage(ctx.new_page(), url).open() for _ in range(2)]
    yield mps
    errors = [e for mp in mps for e in mp.errors]
    ctx.close()
    assert not errors, f"page errors: {errors}"


def test_suggest_accept_undo(pages: list[MapPage],
                             localizable: tuple[str, int, tuple[float, float]]) -> None:
    import httpx

    url, point, truth = localizable
    mp, other = pages
    other_loads = other.js("rm.details.proposals.loads")
    before = mp.select(point, percent=100)
    mp.page.click("#details .d-suggest")
    # the proposal: shown in the details, a ghost and an arrow on the map
    mp.page.wait_for_selector("#details .d-accept", timeout=60000)
    text = mp.page.inner_text("#details .d-suggestion")
    assert "confident" in text and "no confident" not in text, text
    prop = mp.js(f"rm.details.proposals.get({point})")
    assert np.hypot(prop["x"] - truth[0], prop["y"] - truth[1]) < 0.5, (prop, truth)
    assert np.allclose(prop["from"], before)
    mp.page.wait_for_function(
        f"() => !!window.rovermap.details.proposals.images.get({point})", timeout=10000)
    feats = mp.js("rm.details.proposals.source.getFeatures().map(f => f.getGeometry()"
                  ".getType())")
    assert sorted(feats) == ["LineString", "Point"]
    mp.settle()
    mp.shot("proposals-ghost")
    # the other page hears of it through the change stream (no reload of the page)
    other.page.wait_for_function(
        f"() => !!window.rovermap.details.proposals.get({point})", timeout=10000)
    assert other.js("rm.details.proposals.loads") > other_loads
    # accept: an ordinary correction, automatic, by the account the page is logged in as
    mp.page.click("#details .d-accept")
    mp.page.wait_for_function(
        f"() => !window.rovermap.details.proposals.get({point})", timeout=10000)
    hist = httpx.get(f"{url}/api/history").json()
    me = httpx.get(f"{url}/api/me").json()
    ev = hist[-1]
    assert ev["kind"] == "move" and ev["point"] == point and ev["auto"]
    assert ev["user"] == me["name"]
    assert np.allclose(ev["to"], [prop["x"], prop["y"]])
    assert ev["heading_deg"] == pytest.approx(prop["heading_deg"])
    mp.page.wait_for_function(f"() => window.rovermap.sync.version >= {ev['id']}")
    assert np.allclose(mp.js(f"rm.traverse.position({point})"), [prop["x"], prop["y"]])
    assert not mp.js("rm.details.proposals.source.getFeatures().length")
    t = httpx.get(f"{url}/api/traverse").json()
    assert t["mosaic_rotations"][str(point)] == pytest.approx(prop["rotation_deg"], abs=1e-3)
    other.page.wait_for_function(
        f"() => !window.rovermap.details.proposals.get({point})", timeout=10000)
    # undo reverts it: the location is drawn where it was
    mp.page.click("#undo")
    mp.page.wait_for_function(f"() => window.rovermap.sync.version > {ev['id']}")
    mp.settle()
    assert np.allclose(mp.js(f"rm.traverse.position({point})"), before)
    hist = httpx.get(f"{url}/api/history").json()
    assert [e["kind"] for e in hist[-2:]] == ["move", "undo"]
    t = httpx.get(f"{url}/api/traverse").json()
    assert str(point) not in t["anchors"] and str(point) not in t["mosaic_rotations"]
