"""Spirit's real traverse in the browser (issue 10 items 1 and 7): import the Analyst's
Notebook table through the CLI, see its locations (thinned at 5 %, never the selected one),
the reference path and the layers panel, and correct a location by dragging it."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from tests.browser.conftest import VIEWPORT, MapPage
from tests.conftest import realdata, running_server


@pytest.fixture(scope="module")
def spirit_page(tmp_path_factory: pytest.TempPathFactory, browser: Any) -> Iterator[MapPage]:
    table = realdata("traverse/mer2_spirit/MERA-MER2-Spirit_traverse_path.csv")
    data = tmp_path_factory.mktemp("spirit") / "data"
    subprocess.run([sys.executable, "-m", "rovermap", "--data", str(data), "traverse", "add",
                    str(table)], check=True, capture_output=True, timeout=120)
    # the session's Chromium (one Playwright per process: a second one cannot start beside it)
    with running_server(data) as url:
        page = browser.new_page(viewport=VIEWPORT)
        mp = MapPage(page, url).open()
        yield mp
        page.close()


def test_locations_reference_and_layers_panel(spirit_page: MapPage) -> None:
    mp = spirit_page
    info: Any = mp.js("({n: rm.traverse.data.n, loc: rm.traverse.data.diamonds.length, "
                      "ref: rm.traverse.data.referenceN, "
                      "refShown: rm.traverse.referenceLayer.getVisible()})")
    assert info == {"n": 8804, "loc": 8528, "ref": 8804, "refShown": True}
    rows = mp.page.eval_on_selector_all("#layers li", "ls => ls.map(l => l.dataset.layer || "
                                        "l.className)")
    assert rows[0] == "rm-layer-hint"  # no basemap: says how to add one
    assert {"graticule", "traverse", "locations", "reference"} <= set(rows)
    # nothing to show, not listed: the imported table has no places, and no mosaics are added
    assert "places" not in rows and "mosaics" not in rows
    # at 5 % the diamonds are thinned to one per 16 px, yet some are drawn
    mid = mp.js("rm.traverse.position(rm.traverse.data.diamonds[4000])")
    mp.set_view(mid, 5)
    drawn = mp.js("rm.traverse.path.drawnDiamonds")
    assert 0 < drawn < 8528
    # the selected location is drawn even where thinning would hide it
    hidden = mp.js("(() => { const s = rm.traverse.path.shownDiamonds(rm.view.getResolution());"
                   " const all = rm.traverse.data.diamonds; for (const i of all) "
                   "{ if (!s.includes(i)) return i; } return -1; })()")
    assert hidden >= 0
    mp.js("rm.select(arg)", hidden)
    mp.settle()
    assert mp.js("rm.traverse.path.shownDiamonds(rm.view.getResolution()).includes(arg)", hidden)
    mp.js("rm.select(-1)")
    # hiding the locations in the layers panel hides the diamonds
    mp.page.click("#layers li[data-layer=locations] input[type=checkbox]")
    mp.settle()
    assert mp.js("rm.traverse.path.drawnDiamonds") == 0
    mp.page.click("#layers li[data-layer=locations] input[type=checkbox]")
    mp.settle()
    assert not mp.errors, mp.errors


def test_drag_a_location(spirit_page: MapPage) -> None:
    mp = spirit_page
    # a drive end (several rows can share its position: the click takes the one drawn there)
    pos = mp.js("rm.traverse.position(rm.traverse.data.diamonds[4000])")
    mp.set_view(pos, 400)
    px, py = mp.pixel_of(*pos)
    mp.page.mouse.click(px, py)
    mp.page.wait_for_selector("#details[data-idx]")
    idx = int(mp.js("rm.traverse.selected"))
    assert idx in mp.js("Array.from(rm.traverse.data.diamonds)")
    before = mp.js("rm.traverse.position(arg)", idx)
    px, py = mp.pixel_of(*before)
    mp.press_and_drag(px, py, steps=10, dx=3, dy=2)
    mp.page.mouse.up()
    mp.page.wait_for_function("(i) => window.rovermap.traverse.data.anchors.has(i)", arg=idx,
                              timeout=15000)
    anchors = httpx.get(f"{mp.base}/api/traverse").json()["anchors"]
    assert str(idx) in anchors
    moved = anchors[str(idx)]
    assert abs(moved[0] - before[0]) > 0.5 or abs(moved[1] - before[1]) > 0.5
    assert not mp.errors, mp.errors
