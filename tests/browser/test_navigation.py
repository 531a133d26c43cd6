"""The map view's navigation controls (paper section II, Fig. 2)."""

from __future__ import annotations

import math
import re

import pytest

pytestmark = pytest.mark.browser


def test_page_layout_controls(map_page):
    """Overview upper left, zoom readout upper right, scale lower left, tools above the map."""
    p = map_page.page
    mapbox = map_page.map_box()
    ov = p.locator(".rm-overview").bounding_box()
    zoom = p.locator(".rm-zoom").bounding_box()
    scale = p.locator(".ol-scale-line").bounding_box()
    tools = p.locator("#tools").bounding_box()
    cx, cy = mapbox["x"] + mapbox["width"] / 2, mapbox["y"] + mapbox["height"] / 2
    assert ov["x"] < cx and ov["y"] < cy, "overview not in the upper left"
    assert zoom["x"] > cx and zoom["y"] < cy, "zoom readout not in the upper right"
    assert scale["x"] < cx and scale["y"] > cy, "scale legend not in the lower left"
    assert tools["y"] + tools["height"] <= mapbox["y"] + 1, "tools not above the map"
    assert tools["x"] + tools["width"] > cx, "tools not at the right"
    for tid in ("zoom-in", "zoom-out", "zoom-fit", "query", "ruler"):
        assert p.locator(f"#tool-{tid}").is_visible()
    box_style = p.locator(".ol-overviewmap-box").evaluate(
        "e => getComputedStyle(e).borderTopColor")
    assert box_style == "rgb(255, 235, 0)", box_style  # yellow
    map_page.shot("map")


def test_scale_line_is_sensible(map_page):
    for pct in (25, 100, 400):
        map_page.set_view([0, 0], pct)
        inner = map_page.page.locator(".ol-scale-line-inner")
        text = inner.inner_text()
        m = re.fullmatch(r"([\d.]+)\s*(mm|cm|m|km)", text.strip())
        assert m, text
        metres = float(m[1]) * {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "km": 1e3}[m[2]]
        width = inner.evaluate("e => parseFloat(e.style.width)")  # ol.css animates the box
        res = map_page.js("rm.view.getResolution()")
        assert metres == pytest.approx(width * res, rel=0.03), (text, width, res)


def test_pan_by_click_and_drag(map_page):
    map_page.set_view([0, 0], 100)
    res = map_page.js("rm.view.getResolution()")
    box = map_page.map_box()
    x0, y0 = box["x"] + 300, box["y"] + 300
    # away from the traverse diamonds: nothing is selected, so this pans
    p = map_page.page
    p.mouse.move(x0 - 5, y0)
    p.mouse.down()
    p.mouse.move(x0, y0)  # OpenLayers starts the drag on the first move
    for k in range(1, 11):
        p.mouse.move(x0 + 12 * k, y0 + 6 * k)
    p.mouse.up()
    map_page.settle()
    cx, cy = map_page.js("rm.view.getCenter()")
    assert cx == pytest.approx(-120 * res, abs=2 * res)
    assert cy == pytest.approx(60 * res, abs=2 * res)
    assert map_page.js("rm.view.getResolution()") == pytest.approx(res)


def test_wheel_zoom_about_the_pointer(map_page):
    map_page.set_view([0, 0], 50)
    box = map_page.map_box()
    px, py = box["x"] + 200, box["y"] + 150
    before = map_page.coord_at(px, py)
    res0 = map_page.js("rm.view.getResolution()")
    p = map_page.page
    p.mouse.move(px, py)
    p.mouse.wheel(0, -300)
    p.wait_for_function("r => rovermap.view.getResolution() < r * 0.9 && "
                        "!rovermap.view.getAnimating()", arg=res0)
    map_page.settle()
    res1 = map_page.js("rm.view.getResolution()")
    assert res1 < res0 * 0.9, "wheel up did not zoom in"
    after = map_page.coord_at(px, py)
    assert math.dist(before, after) < 2 * res1, (before, after)
    p.mouse.wheel(0, 300)
    p.wait_for_function("r => rovermap.view.getResolution() > r * 1.1 && "
                        "!rovermap.view.getAnimating()", arg=res1)
    map_page.settle()
    assert map_page.js("rm.view.getResolution()") > res1 * 1.1, "wheel down did not zoom out"


def test_right_drag_zooms_to_fit_the_rectangle(map_page):
    map_page.set_view([0, 0], 50)
    box = map_page.map_box()
    a = (box["x"] + 300, box["y"] + 200)
    b = (box["x"] + 420, box["y"] + 290)
    ca, cb = map_page.coord_at(*a), map_page.coord_at(*b)
    p = map_page.page
    opened = p.evaluate("() => { window.__ctx = 0; document.querySelector('#map')"
                        ".addEventListener('contextmenu', e => { if (!e.defaultPrevented)"
                        " window.__ctx++; }); return true; }")
    assert opened
    p.mouse.move(*a)
    p.mouse.down(button="right")
    for k in range(1, 9):
        p.mouse.move(a[0] + (b[0] - a[0]) * k / 8, a[1] + (b[1] - a[1]) * k / 8)
    res0 = map_page.js("rm.view.getResolution()")
    p.mouse.up(button="right")
    p.wait_for_function("r => rovermap.view.getResolution() < r && "
                        "!rovermap.view.getAnimating()", arg=res0)
    map_page.settle()
    assert p.evaluate("() => window.__ctx") == 0, "the context menu was not suppressed"
    ext = map_page.js("rm.view.calculateExtent(rm.map.getSize())")
    # the rectangle fits: contained, and fills the view in one direction
    assert ext[0] <= min(ca[0], cb[0]) + 1e-6 and ext[2] >= max(ca[0], cb[0]) - 1e-6
    assert ext[1] <= min(ca[1], cb[1]) + 1e-6 and ext[3] >= max(ca[1], cb[1]) - 1e-6
    fill = max(abs(cb[0] - ca[0]) / (ext[2] - ext[0]), abs(cb[1] - ca[1]) / (ext[3] - ext[1]))
    assert fill == pytest.approx(1.0, abs=0.02)
    centre = map_page.js("rm.view.getCenter()")
    assert centre[0] == pytest.approx((ca[0] + cb[0]) / 2, abs=0.05)
    assert centre[1] == pytest.approx((ca[1] + cb[1]) / 2, abs=0.05)


def test_zoom_readout_typing(map_page):
    p = map_page.page
    label = p.locator(".rm-zoom-label")
    label.click()
    field = p.locator(".rm-zoom-input")
    assert field.is_visible()
    field.fill("250")
    field.press("Enter")
    map_page.settle()
    assert label.inner_text() == "250 %"
    res = map_page.js("rm.view.getResolution()")
    assert res == pytest.approx(map_page.js("rm.fullResolution") * 100 / 250)
    # Escape cancels
    label.click()
    field.fill("10")
    field.press("Escape")
    map_page.settle()
    assert label.inner_text() == "250 %"
    assert map_page.js("rm.view.getResolution()") == pytest.approx(res)
    # nonsense is refused and the field stays open
    label.click()
    field.fill("lots")
    field.press("Enter")
    assert field.is_visible() and "rm-invalid" in (field.get_attribute("class") or "")
    field.press("Escape")


def test_zoom_buttons(map_page):
    map_page.set_view([0, 0], 100)
    map_page.page.click("#tool-zoom-in")
    map_page.settle(250)
    assert map_page.page.locator(".rm-zoom-label").inner_text() == "200 %"
    map_page.page.click("#tool-zoom-out")
    map_page.page.click("#tool-zoom-out")
    map_page.settle(250)
    assert map_page.page.locator(".rm-zoom-label").inner_text() == "50 %"
    map_page.page.click("#tool-zoom-fit")
    map_page.settle(250)
    ext = map_page.js("rm.view.calculateExtent(rm.map.getSize())")
    site = map_page.js("rm.extent")
    assert ext[0] <= site[0] + 1e-6 and ext[2] >= site[2] - 1e-6
    assert ext[1] <= site[1] + 1e-6 and ext[3] >= site[3] - 1e-6


def test_overview_box_drag_pans_at_fixed_zoom(map_page):
    map_page.set_view([0, 0], 400)
    res = map_page.js("rm.view.getResolution()")
    ovres = map_page.page.evaluate(
        "() => window.rovermap.map.getControls().getArray().find(c => c.getOverviewMap)"
        ".getOverviewMap().getView().getResolution()")
    boxel = map_page.page.locator(".ol-overviewmap-box")
    bb = boxel.bounding_box()
    x0, y0 = bb["x"] + bb["width"] / 2, bb["y"] + bb["height"] / 2
    p = map_page.page
    p.mouse.move(x0, y0)
    p.mouse.down()
    for k in range(1, 6):
        p.mouse.move(x0 + 4 * k, y0 + 2 * k)
    p.mouse.up()
    map_page.settle(200)
    cx, cy = map_page.js("rm.view.getCenter()")
    assert map_page.js("rm.view.getResolution()") == pytest.approx(res), "zoom changed"
    assert cx == pytest.approx(20 * ovres, rel=0.15, abs=ovres)
    assert cy == pytest.approx(-10 * ovres, rel=0.15, abs=ovres)


def test_pointer_readout_both_ways(map_page):
    map_page.set_view([0, 0], 100)
    box = map_page.map_box()
    map_page.page.mouse.move(box["x"] + box["width"] / 2 + 40, box["y"] + box["height"] / 2)
    text = map_page.page.locator("#pointer").inner_text()
    m = re.match(r"x (-?[\d.]+) m, y (-?[\d.]+) m \| lat (-?[\d.]+)°, lon ([\d.]+)° E", text)
    assert m, text
    assert float(m[1]) == pytest.approx(40 * map_page.js("rm.view.getResolution()"), abs=0.3)
    lon, lat = map_page.js("rm.siteToLonLat(arg[0], arg[1])", [float(m[1]), float(m[2])])
    assert float(m[3]) == pytest.approx(lat, abs=1e-7)
    assert float(m[4]) == pytest.approx(lon % 360, abs=1e-7)


def test_basemap_crisp_above_100_percent(map_page):
    """Above 100 % the basemap is drawn without smoothing: magnified pixels are flat blocks."""
    map_page.set_view([0.1, 0.1], 800)
    map_page.frames()
    flat = map_page.page.evaluate("""() => {
      const c = document.querySelector('#map canvas');
      const ctx = c.getContext('2d');
      const w = c.width, h = c.height;
      const d = ctx.getImageData(Math.floor(w / 2) - 40, Math.floor(h / 2), 80, 1).data;
      // count distinct colours along 80 screen px = 10 basemap px at 800 %
      const s = new Set();
      for (let i = 0; i < d.length; i += 4) s.add(d[i] + ',' + d[i + 1] + ',' + d[i + 2]);
      return s.size;
    }""")
    assert flat <= 14, f"{flat} colours in 10 magnified pixels: smoothed"
