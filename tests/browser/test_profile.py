"""The elevation profile under the ruler's line (web/src/tools/profile.js, GET /api/profile)."""

from __future__ import annotations

import httpx
import pytest

pytestmark = pytest.mark.browser


def test_ruler_line_shows_the_dem_profile(map_page, server):
    mp = map_page
    mp.set_view([0, 0], 100)
    mp.page.click("#tool-ruler")
    box = mp.map_box()
    a_px = (box["x"] + 300, box["y"] + 400)
    mp.page.mouse.click(*a_px)
    mp.page.wait_for_timeout(350)  # not a double click
    assert mp.page.locator("#profile-result").is_hidden()
    mp.page.mouse.click(a_px[0] + 300, a_px[1] - 100)
    mp.page.wait_for_selector("#profile-result[data-state=done]")
    panel = mp.page.locator("#profile-result")
    assert panel.locator("svg polyline").count() >= 1
    a, b = mp.js("rm.toolbar.active.points")
    doc = httpx.get(f"{server}/api/profile",
                    params={"line": f"{a[0]},{a[1]},{b[0]},{b[1]}", "n": 256}).json()
    assert doc["dem"] is not None
    text = panel.inner_text()
    assert doc["dem"]["name"] in text
    assert f"{doc['dem']['min']:.2f} to {doc['dem']['max']:.2f} m" in text
    # a third click starts a new measurement: the profile goes away
    mp.page.wait_for_timeout(350)
    mp.page.mouse.click(a_px[0] + 10, a_px[1])
    mp.page.wait_for_selector("#ruler-result[data-state=partial]")
    assert mp.page.locator("#profile-result").is_hidden()
    mp.page.click("#tool-ruler")
    assert mp.page.locator("#profile-result").is_hidden()


@pytest.mark.parametrize("n", [2, 256])
def test_profile_api_on_the_demo_site(server, n):
    doc = httpx.get(f"{server}/api/profile", params={"line": "-50,0,50,0", "n": n}).json()
    assert len(doc["distance_m"]) == n and doc["dem"]["elevation"][0] is not None
