"""Map tools (query, ruler), the layer list and the place names (paper section II)."""

from __future__ import annotations

import math
import re

import pytest

pytestmark = pytest.mark.browser

SITE_RE = r"x (-?[\d.]+) m, y (-?[\d.]+) m"
LONLAT_RE = r"lat (-?[\d.]+)°, lon ([\d.]+)° E"


def _click_map(mp, x, y):
    px, py = mp.pixel_of(x, y)
    mp.page.mouse.click(px, py)


def test_query_tool(map_page, api):
    mp = map_page
    mp.set_view([0, 0], 100)
    mp.page.click("#tool-query")
    assert mp.page.get_attribute("#tool-query", "aria-pressed") == "true"
    _click_map(mp, 10.0, -20.0)
    mp.page.wait_for_selector("#query-result[data-state=done]")
    panel = mp.page.locator("#query-result")
    site = re.search(SITE_RE, panel.locator(".q-site").inner_text())
    assert site, panel.inner_text()
    x, y = float(site[1]), float(site[2])
    assert x == pytest.approx(10.0, abs=0.3) and y == pytest.approx(-20.0, abs=0.3)
    ll = re.search(LONLAT_RE, panel.locator(".q-lonlat").inner_text())
    truth = api.get("/api/query", params={"x": x, "y": y}).json()
    assert float(ll[1]) == pytest.approx(truth["lat"], abs=2e-7)
    assert float(ll[2]) == pytest.approx(truth["lon"] % 360, abs=2e-7)
    pixels = panel.locator(".q-pixel").all_inner_texts()
    assert len(pixels) == len(truth["pixels"]) >= 1
    # the displayed coordinates are rounded to 1 cm, the pixel may differ at a pixel edge
    exact = mp.page.evaluate("() => window.rovermap.toolbar.active.layer.getSource()"
                             ".getFeatures()[0].getGeometry().getCoordinates()")
    truth = api.get("/api/query", params={"x": exact[0], "y": exact[1]}).json()
    for text, p in zip(pixels, truth["pixels"], strict=True):
        assert text.endswith("pixel " + ", ".join(_num(v) for v in p["value"])), (text, p)
    elev = panel.locator(".q-elevation").inner_text()
    if truth["elevation"] is None:
        assert "no DEM" in elev
    else:
        assert f"{truth['elevation']['value']:.2f} m" in elev
    mp.page.click("#tool-query")  # off again
    assert mp.page.locator("#query-result").is_hidden()


def _num(v):
    return str(int(v)) if float(v).is_integer() else str(v)


def test_ruler_distance_and_bearing(map_page):
    mp = map_page
    mp.set_view([0, 0], 100)
    mp.page.click("#tool-ruler")
    res = mp.js("rm.view.getResolution()")
    box = mp.map_box()
    # two clicks 120 px right, 160 px up of each other: 3-4-5 triangle, 200 px apart
    a_px = (box["x"] + 300, box["y"] + 500)
    b_px = (a_px[0] + 120, a_px[1] - 160)
    mp.page.mouse.click(*a_px)
    mp.page.wait_for_timeout(350)  # not a double click
    mp.page.mouse.click(*b_px)
    mp.page.wait_for_selector("#ruler-result[data-state=done]")
    panel = mp.page.locator("#ruler-result")
    dist = re.search(r"([\d.]+) m", panel.locator(".r-distance").inner_text())
    bearing = re.search(r"([\d.]+)°", panel.locator(".r-bearing").inner_text())
    # the known geometry, to the pixel the browser rounds the clicks to
    assert float(dist[1]) == pytest.approx(200 * res, abs=2 * res)
    expected_bearing = math.degrees(math.atan2(120, 160))  # 36.87° clockwise from north
    assert float(bearing[1]) == pytest.approx(expected_bearing, abs=0.5)
    # exactly, for the points the tool recorded
    a, b = mp.js("rm.toolbar.active.points")
    assert float(dist[1]) == pytest.approx(math.dist(a, b), abs=0.0051)
    exact = math.degrees(math.atan2(b[0] - a[0], b[1] - a[1])) % 360
    assert float(bearing[1]) == pytest.approx(exact, abs=0.051)
    for cls, pt in (("r-p1", a), ("r-p2", b)):
        text = panel.locator(f".{cls}").inner_text()
        s = re.search(SITE_RE, text)
        ll = re.search(LONLAT_RE, text)
        assert float(s[1]) == pytest.approx(pt[0], abs=0.006)
        assert float(s[2]) == pytest.approx(pt[1], abs=0.006)
        lon, lat = mp.js("rm.siteToLonLat(arg[0], arg[1])", pt)
        assert float(ll[1]) == pytest.approx(lat, abs=1e-7)
        assert float(ll[2]) == pytest.approx(lon % 360, abs=1e-7)
    # a third click starts again
    mp.page.wait_for_timeout(350)
    mp.page.mouse.click(a_px[0] + 10, a_px[1])
    mp.page.wait_for_selector("#ruler-result[data-state=partial]")


def test_ruler_bearing_west_is_270(map_page):
    mp = map_page
    mp.set_view([0, 0], 100)
    mp.page.click("#tool-ruler")
    box = mp.map_box()
    mp.page.mouse.click(box["x"] + 500, box["y"] + 400)
    mp.page.wait_for_timeout(350)
    mp.page.mouse.click(box["x"] + 400, box["y"] + 400)
    mp.page.wait_for_selector("#ruler-result[data-state=done]")
    assert "270.0°" in mp.page.locator(".r-bearing").inner_text()


def _layers(api):
    return {lay["id"]: lay for lay in api.get("/api/layers").json()}


def test_layer_visibility_opacity_order(map_page, api):
    mp = map_page
    before = _layers(api)
    assert len(before) >= 2, "the test project needs two tile layers"
    # the map's own layers are listed only when they have something to show (the mosaics
    # row once the mosaics are loaded: wait for it rather than race the page)
    mp.page.wait_for_function(
        "() => ['traverse', 'locations', 'mosaics', 'graticule'].every(id => "
        "document.querySelector(`#layers li[data-layer='${id}']`))", timeout=10000)
    rows = mp.page.eval_on_selector_all("#layers li", "ls => ls.map(l => l.dataset.layer)")
    has_ref = api.get("/api/traverse").json().get("reference") is not None
    assert ("reference" in rows) is has_ref
    assert {"traverse", "locations", "mosaics", "graticule"} <= set(rows)
    top = max(before.values(), key=lambda lay: lay["position"])
    row = mp.page.locator(f".rm-layer[data-layer='{top['id']}']")
    # visibility
    box = row.locator(".rm-layer-visible")
    was = box.is_checked()
    with mp.patched(f"/api/layers/{top['id']}"):
        box.click()
    assert mp.js("rm.byId.get(arg).getVisible()", top["id"]) is (not was)
    assert _layers(api)[top["id"]]["visible"] is (not was)
    # opacity
    slider = row.locator(".rm-layer-opacity")
    slider.fill("0.65")
    with mp.patched(f"/api/layers/{top['id']}"):
        slider.dispatch_event("change")
    assert mp.js("rm.byId.get(arg).getOpacity()", top["id"]) == pytest.approx(0.65)
    assert _layers(api)[top["id"]]["opacity"] == pytest.approx(0.65)
    # order: move the top layer down one (two PATCHes, the one below last)
    below = max((lay for lay in before.values() if lay["id"] != top["id"]),
                key=lambda lay: lay["position"])
    with mp.patched(f"/api/layers/{below['id']}"):
        row.locator(".rm-layer-down").click()
    after = _layers(api)
    assert after[top["id"]]["position"] == below["position"]
    assert after[below["id"]]["position"] == top["position"]
    z_top = mp.js("rm.byId.get(arg).getZIndex()", top["id"])
    z_below = mp.js("rm.byId.get(arg).getZIndex()", below["id"])
    assert z_top < z_below
    first = mp.page.locator(".rm-layer").first.get_attribute("data-layer")
    assert first == below["id"], "the list shows the top layer first"
    # ... and back up, restoring what the other tests expect
    with mp.patched(f"/api/layers/{below['id']}"):
        mp.page.locator(f".rm-layer[data-layer='{top['id']}'] .rm-layer-up").click()
    with mp.patched(f"/api/layers/{top['id']}"):
        mp.page.locator(f".rm-layer[data-layer='{top['id']}'] .rm-layer-visible").click()
    restored = _layers(api)
    assert restored[top["id"]]["position"] == top["position"]
    assert restored[top["id"]]["visible"] is was
    slider = mp.page.locator(f".rm-layer[data-layer='{top['id']}'] .rm-layer-opacity")
    slider.fill(str(top["opacity"]))
    with mp.patched(f"/api/layers/{top['id']}"):
        slider.dispatch_event("change")
    assert _layers(api)[top["id"]]["opacity"] == pytest.approx(top["opacity"])


def test_place_labels(map_page, api):
    mp = map_page
    places = api.get("/api/places").json()
    assert places, "the test project has places"
    shown = mp.page.evaluate("""() => {
      const l = window.rovermap.map.getLayers().getArray().find(l => l.get('id') === 'places');
      return l.getSource().getFeatures().map(f => {
        const s = l.getStyleFunction()(f, 1);
        return [f.get('name'), s.getText().getText(), ...f.getGeometry().getCoordinates()];
      });
    }""")
    assert sorted(n for n, *_ in shown) == sorted(p["name"] for p in places)
    for name, label, x, y in shown:
        truth = next(p for p in places if p["name"] == name)
        assert label == name
        assert (x, y) == pytest.approx((truth["x"], truth["y"]))
    # the labels are drawn: the canvas differs where a label is when the layer is hidden
    p0 = places[0]
    mp.set_view([p0["x"], p0["y"]], 100)
    px, py = mp.js("rm.map.getPixelFromCoordinate(arg)", [p0["x"], p0["y"]])
    # every canvas of the main map (the mosaics have their own between basemap and labels)
    grab = """(arg) => { const first = document.querySelector('#map canvas');
      let s = 0;
      for (const c of document.querySelectorAll('#map canvas')) {
        if (c.width !== first.width || c.height !== first.height) continue;  // overview
        const r = c.width / c.getBoundingClientRect().width;
        const d = c.getContext('2d').getImageData(Math.round((arg[0] - 30) * r),
          Math.round((arg[1] - 22) * r), Math.round(60 * r), Math.round(16 * r)).data;
        for (let i = 0; i < d.length; i++) s += d[i];
      }
      return s; }"""
    with_labels = mp.page.evaluate(grab, [px, py])
    mp.js("rm.map.getLayers().getArray().find(l => l.get('id') === 'places').setVisible(false)")
    mp.settle()
    without = mp.page.evaluate(grab, [px, py])
    mp.js("rm.map.getLayers().getArray().find(l => l.get('id') === 'places').setVisible(true)")
    mp.settle()
    assert with_labels != without, "no label drawn above the place"
