"""The traverse, its Navcam locations and interactive localization correction (paper II, III.B):
diamonds from 5 %, the details panel, dragging with the fabric stretch (checked against the
Python reference `rovermap.fabric.stretch`), nudges, typed entry, undo/redo, shared editing,
conflicts and export."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from rovermap.fabric import stretch

pytestmark = pytest.mark.browser


def _trav(api):
    return api.get("/api/traverse").json()


def _diamonds(t):
    return [i for i, p in enumerate(t["pairs"]) if p >= 3]


def _reference(t, extra=None):
    """The Python fabric stretch of the traverse's reported path through its anchors."""
    reported = np.asarray(t["reported"], dtype=float).reshape(-1, 2)
    anchors = {int(k): tuple(v) for k, v in t["anchors"].items()}
    anchors.update(extra or {})
    return stretch(reported, anchors)


def _corrected(mp):
    return np.asarray(mp.js("Array.from(rm.traverse.data.corrected)")).reshape(-1, 2)


def _wait_version(mp, version, timeout=5.0):
    mp.page.wait_for_function(f"() => window.rovermap.sync.version >= {version}",
                              timeout=timeout * 1000)
    mp.page.wait_for_function("() => !window.rovermap.loading.busy")


def test_diamonds_only_from_5_percent(map_page, api):
    mp = map_page
    t = _trav(api)
    idx = _diamonds(t)[len(_diamonds(t)) // 2]
    # at 5 % the diamonds are thinned by screen distance (pathlayer.js): take one drawn there
    mp.set_view(mp.js("rm.traverse.position(arg)", idx), 5)
    shown = mp.js("Array.from(rm.traverse.path.shownDiamonds(rm.view.getResolution()))")
    idx = min(shown, key=lambda i: abs(i - idx))
    pos = mp.js("rm.traverse.position(arg)", idx)
    counts = mp.js("rm.traverse.data.diamonds.length")
    assert counts == len(_diamonds(t))
    for pct, shown in ((4.9, False), (5, True), (50, True)):
        mp.set_view(pos, pct)
        assert mp.js("rm.traverse.diamondsVisible()") is shown, pct
        assert (mp.js("rm.traverse.path.drawnDiamonds") > 0) is shown, pct
        px, py = mp.pixel_of(*pos)
        mp.click_map(px, py)
        assert mp.js("rm.traverse.selected") == (idx if shown else -1), pct
        mp.js("rm.select(-1)")


def test_details_panel(map_page, api):
    mp = map_page
    t = _trav(api)
    idx = _diamonds(t)[0]
    mp.select(idx)
    loc = api.get(f"/api/locations/{idx}").json()
    d = mp.page.locator("#details")
    assert d.locator("h2").text_content() == f"Location {idx}"
    assert d.locator(".d-sol").inner_text() == str(loc["sol"])
    assert d.locator(".d-sitedrive").inner_text() == f"{loc['site']} / {loc['drive']}"
    assert d.locator(".d-pairs").inner_text() == str(loc["pairs"])
    rep = d.locator(".d-reported").inner_text()
    assert f"x {loc['reported'][0]:.2f} m, y {loc['reported'][1]:.2f} m" in rep and "lat " in rep
    cor = d.locator(".d-corrected").inner_text()
    assert f"x {loc['corrected'][0]:.2f} m" in cor and "lon " in cor
    assert d.locator(".d-history").count() == 1
    meta = d.locator(".d-meta").inner_text()
    if loc["meta"]:
        assert loc["meta"][0]["kind"] in meta
    mp.page.click(".d-close")
    assert mp.page.locator("#details").is_hidden()
    assert mp.js("rm.traverse.selected") == -1


def test_drag_bends_path_like_the_reference_and_undo_redo(map_page, api, new_map_page):
    mp = map_page
    t0 = _trav(api)
    dia = _diamonds(t0)
    idx = dia[len(dia) // 2]
    pos = mp.select(idx)
    px, py = mp.pixel_of(*pos)
    page = mp.page
    mp.press_and_drag(px, py, 20, 3, -2)
    mp.frames()  # the last animation frame
    # live, during the drag: the line's coordinates are the reference stretch
    live = mp.js("rm.traverse.position(arg)", idx)
    res = mp.js("rm.view.getResolution()")
    assert live[0] - pos[0] == pytest.approx(60 * res, abs=2 * res)
    assert live[1] - pos[1] == pytest.approx(40 * res, abs=2 * res)
    expected = _reference(t0, {idx: tuple(live)})
    got = _corrected(mp)
    np.testing.assert_allclose(got, expected, atol=1e-6)
    moved = np.flatnonzero(np.hypot(*(got - np.asarray(t0["corrected"]).reshape(-1, 2)).T) > 1e-9)
    assert moved.size > 1 and moved.min() < idx < moved.max(), "neighbours did not follow"
    rebends = mp.js("rm.rebender.count")
    page.mouse.up()
    assert rebends <= 21, "more re-bends than pointer events"
    _wait_version(mp, t0["version"] + 1)
    t1 = _trav(api)
    assert t1["anchors"][str(idx)] == pytest.approx(live, abs=1e-6)
    np.testing.assert_allclose(_corrected(mp), _reference(t1), atol=1e-6)
    np.testing.assert_allclose(_corrected(mp), np.asarray(t1["corrected"]).reshape(-1, 2),
                               atol=1e-6)
    # a reload (a new page) shows the same path
    other = new_map_page()
    np.testing.assert_allclose(_corrected(other), _corrected(mp), atol=1e-9)
    other.page.close()
    # undo (button) and redo (keyboard)
    page.click("#undo")
    _wait_version(mp, t1["version"] + 1)
    t2 = _trav(api)
    assert str(idx) not in t2["anchors"] or t2["anchors"] == t0["anchors"]
    np.testing.assert_allclose(_corrected(mp), np.asarray(t0["corrected"]).reshape(-1, 2),
                               atol=1e-6)
    page.locator("#map").focus()
    page.keyboard.press("Control+Shift+Z")
    _wait_version(mp, t2["version"] + 1)
    np.testing.assert_allclose(_corrected(mp), np.asarray(t1["corrected"]).reshape(-1, 2),
                               atol=1e-6)
    page.keyboard.press("Control+Z")
    _wait_version(mp, t2["version"] + 2)
    assert _trav(api)["anchors"] == t0["anchors"]


def _line_pixels(mp, pts, away_from, min_px=14.0):
    """Page pixels of path points in the map and at least ``min_px`` from ``away_from``
    (the selected diamond, drawn in yellow over the line)."""
    box = mp.map_box()
    out = []
    for x, y in pts:
        px, py = mp.pixel_of(x, y)
        inside = box["x"] + 8 < px < box["x"] + box["width"] - 8 and \
            box["y"] + 8 < py < box["y"] + box["height"] - 8
        if inside and np.hypot(px - away_from[0], py - away_from[1]) >= min_px:
            out.append((px, py))
    return out


def _white_share(mp, pixels):
    """Share of ``pixels`` where the screenshot shows the white line (within 1 px)."""
    from io import BytesIO

    from PIL import Image

    img = np.asarray(Image.open(BytesIO(mp.page.screenshot())).convert("RGB")).astype(int)
    hits = 0
    for px, py in pixels:
        x, y = round(px), round(py)
        patch = img[y - 1:y + 2, x - 1:x + 2]
        hits += bool((patch.min(axis=2) >= 225).any())
    return hits / max(len(pixels), 1)


def test_line_is_drawn_where_the_path_is_during_and_after_a_drag(map_page, api):
    """The line is drawn where the path is (web/src/pathlayer.js draws it from the buffer the
    drag bends, thinned to half a pixel): along the re-bent path the screenshot shows the
    white line, during the drag and after the drop."""
    mp = map_page
    t0 = _trav(api)
    dia = _diamonds(t0)
    idx = dia[len(dia) // 2]
    pos = mp.select(idx, 200)
    px, py = mp.pixel_of(*pos)
    page = mp.page
    mp.press_and_drag(px, py, 15)
    mp.frames(3)  # the last animation frames
    assert mp.js("rm.rebender.count") > 0
    live = _corrected(mp)
    lo, hi = max(0, idx - 40), min(len(live), idx + 40)
    here = mp.pixel_of(*live[idx])
    during = _line_pixels(mp, live[lo:hi], here)
    assert len(during) >= 10
    share = _white_share(mp, during)
    assert share >= 0.9, f"line drawn at only {share:.0%} of the re-bent path's points"
    page.mouse.up()
    _wait_version(mp, t0["version"] + 1)
    mp.settle(200)
    after = _line_pixels(mp, _corrected(mp)[lo:hi], mp.pixel_of(*_corrected(mp)[idx]))
    share = _white_share(mp, after)
    assert share >= 0.9, f"after the drop, line at only {share:.0%} of the path's points"
    mp.page.click("#undo")
    _wait_version(mp, t0["version"] + 2)


def test_arrow_keys_nudge_by_centimetres(map_page, api):
    mp = map_page
    t0 = _trav(api)
    idx = _diamonds(t0)[1]
    pos = mp.select(idx)
    mp.page.locator("#map").focus()
    for key in ("ArrowRight", "ArrowRight", "ArrowRight", "Shift+ArrowUp", "ArrowLeft"):
        mp.page.keyboard.press(key)
    # live before the debounce sends it
    live = mp.js("rm.traverse.position(arg)", idx)
    assert live == pytest.approx([pos[0] + 0.02, pos[1] + 0.1], abs=1e-6)
    _wait_version(mp, t0["version"] + 1)
    t1 = _trav(api)
    assert t1["version"] == t0["version"] + 1, "the burst was not one correction"
    assert t1["anchors"][str(idx)] == pytest.approx([pos[0] + 0.02, pos[1] + 0.1], abs=1e-6)
    np.testing.assert_allclose(_corrected(mp), _reference(t1), atol=1e-6)
    mp.page.click("#undo")
    _wait_version(mp, t1["version"] + 1)


def test_typed_position_entry(map_page, api):
    mp = map_page
    t0 = _trav(api)
    idx = _diamonds(t0)[2]
    pos = mp.select(idx)
    d = mp.page.locator("#details")
    d.locator(".d-x").fill(f"{pos[0] + 1.5:.2f}")
    d.locator(".d-y").fill(f"{pos[1] - 0.25:.2f}")
    d.locator(".d-move-xy").click()
    _wait_version(mp, t0["version"] + 1)
    got = _trav(api)["anchors"][str(idx)]
    assert got == pytest.approx([round(pos[0] + 1.5, 2), round(pos[1] - 0.25, 2)], abs=1e-9)
    # lon/lat entry: the same place typed as lon/lat lands within a centimetre
    target = [pos[0] - 2.0, pos[1] + 3.0]
    lon, lat = mp.js("rm.siteToLonLat(arg[0], arg[1])", target)
    mp.page.wait_for_function(
        "(x) => document.querySelector('#details .d-corrected').textContent.includes(x)",
        arg=f"x {got[0]:.2f} m")
    d.locator(".d-lon").fill(f"{lon:.9f}")
    d.locator(".d-lat").fill(f"{lat:.9f}")
    d.locator(".d-move-lonlat").click()
    _wait_version(mp, t0["version"] + 2)
    got = _trav(api)["anchors"][str(idx)]
    assert got == pytest.approx(target, abs=0.01)
    assert "move" in mp.page.locator("#details .d-history").inner_text()
    # reset removes the correction
    mp.page.wait_for_selector("#details .d-reset:not([disabled])")
    mp.page.click("#details .d-reset")
    _wait_version(mp, t0["version"] + 3)
    assert str(idx) not in _trav(api)["anchors"]


def test_two_pages_see_each_other_and_stale_edits_conflict(map_page, new_map_page, api):
    a = map_page
    b = new_map_page()
    t0 = _trav(api)
    dia = _diamonds(t0)
    idx = dia[-2]
    pos = a.js("rm.traverse.position(arg)", idx)
    # A corrects; B sees it within a second (Server-Sent Events)
    started = time.monotonic()
    r = a.js("rm.api.postCorrection(arg[0], arg[1], arg[2], rm.sync.version)",
             [idx, pos[0] + 2.0, pos[1] + 1.0, ])
    assert r["version"] == t0["version"] + 1
    b.page.wait_for_function(f"() => window.rovermap.sync.version >= {r['version']}",
                             timeout=1000)
    b.page.wait_for_function(f"""() => {{ const p = window.rovermap.traverse.position({idx});
        return Math.abs(p[0] - {pos[0] + 2.0}) < 1e-6; }}""", timeout=1000)
    assert time.monotonic() - started < 1.5
    # B goes deaf (its stream closed), A corrects again, B's edit is now stale
    b.js("(rm.sync.stream.close(), true)")
    a.js("rm.api.postCorrection(arg[0], arg[1], arg[2], arg[3])",
         [idx, pos[0] + 3.0, pos[1], r["version"]])
    b.select(idx)
    b.page.locator("#map").focus()
    b.page.keyboard.press("ArrowRight")
    b.page.wait_for_selector("#message[data-kind=conflict]", timeout=3000)
    msg = b.page.locator("#message").inner_text()
    assert "someone else corrected" in msg and "refreshed" in msg, msg
    # B refreshed: it shows A's correction, and its own edit was not applied
    b.page.wait_for_function(f"() => window.rovermap.sync.version >= {r['version'] + 1}")
    t2 = _trav(api)
    assert t2["version"] == r["version"] + 1, "the stale edit was applied"
    assert t2["anchors"][str(idx)] == pytest.approx([pos[0] + 3.0, pos[1]])
    assert b.js("rm.traverse.position(arg)", idx) == pytest.approx([pos[0] + 3.0, pos[1]])
    b.shot("conflict")
    # clean up: back to the start state
    api.post("/api/corrections/reset", json={"point": idx, "base_version": t2["version"]})


def test_export_download(map_page):
    mp = map_page
    mp.page.select_option("#export-format", "geojson")
    with mp.page.expect_download() as dl:
        mp.page.click("#export")
    d = dl.value
    assert d.suggested_filename.endswith(".geojson")
    body = Path(d.path()).read_text(encoding="utf-8")
    assert '"LineString"' in body or '"Point"' in body


def test_loading_indicator_shows_progress(context, server):
    page = context.new_page()
    page.add_init_script("""
      window.__loading = [];
      new MutationObserver(() => {
        const e = document.querySelector('#loading');
        if (e && !e.hidden) window.__loading.push(e.textContent);
      }).observe(document, {subtree: true, attributes: true, childList: true,
                            characterData: true});
    """)
    page.goto(server + "/?nocache")
    page.wait_for_selector("body[data-ready=true]")
    page.wait_for_function("() => !window.rovermap.loading.busy")
    seen = page.evaluate("() => window.__loading")
    page.close()
    assert any("Loading tiles" in s for s in seen), seen
    assert any("/" in s for s in seen), "no progress count"


def test_readme_screenshot(map_page, api):
    """The README's screenshot: the whole site, the traverse, a selected location and its
    details (tests/browser/screenshots/readme.png; copied to docs/screenshot.png when
    ROVERMAP_UPDATE_DOCS=1, so that a test run leaves the tree as it was)."""
    mp = map_page
    t = _trav(api)
    idx = _diamonds(t)[len(_diamonds(t)) // 2]
    mp.select(idx, 100)
    mp.js("(rm.view.fit(rm.extent), true)")
    mp.settle(300)
    path = mp.shot("readme")
    assert path.stat().st_size > 10_000
    if os.environ.get("ROVERMAP_UPDATE_DOCS") == "1":
        (Path(__file__).resolve().parents[2] / "docs" / "screenshot.png").write_bytes(
            path.read_bytes())


SHOWN = "[...rm.mosaics.byPoint.keys()].filter(p => rm.mosaics.layerOf(p).getVisible())"


def test_mosaics_follow_their_location(map_page, api):
    mp = map_page
    mosaics = api.get("/api/mosaics").json()
    assert mosaics, "the test project has Navcam mosaics"
    points = [m["point"] for m in mosaics]
    idx = points[0]
    t0 = _trav(api)
    pos = mp.js("rm.traverse.position(arg)", idx)
    # from 50 % only
    for pct, shown in ((40, False), (50, True)):
        mp.set_view(pos, pct)
        assert mp.js("rm.mosaics.layerOf(arg).isVisible(rm.view)", idx) is shown, pct
    # centred on the location's corrected position
    assert mp.js("rm.mosaics.byPoint.get(arg).grid.shift", idx) == pytest.approx(pos)
    mp.select(idx, 200)
    px, py = mp.pixel_of(*pos)
    page = mp.page
    mp.press_and_drag(px, py, 10)
    mp.frames()
    live = mp.js("rm.traverse.position(arg)", idx)
    assert live != pytest.approx(pos)
    assert mp.js("rm.mosaics.byPoint.get(arg).grid.shift", idx) == pytest.approx(live)
    assert mp.js("rm.mosaics.layerOf(arg).getOpacity()", idx) == 0.5  # see-through while dragged
    # mosaics of other moved locations follow too
    for other in points[1:]:
        assert mp.js("rm.mosaics.byPoint.get(arg).grid.shift", other) == pytest.approx(
            mp.js("rm.traverse.position(arg)", other))
    mp.shot("mosaic-drag")
    page.mouse.up()
    _wait_version(mp, t0["version"] + 1)
    assert mp.js("rm.mosaics.layerOf(arg).getOpacity()", idx) == 1
    assert mp.js("rm.mosaics.byPoint.get(arg).grid.shift", idx) == pytest.approx(
        _trav(api)["anchors"][str(idx)])
    # "Show only this mosaic"
    page.wait_for_selector("#details .d-only")
    page.check("#details .d-only")
    visible = mp.js(SHOWN)
    assert visible == [idx]
    page.uncheck("#details .d-only")
    visible = mp.js(SHOWN)
    assert sorted(visible) == sorted(points)
    page.click("#undo")
    _wait_version(mp, t0["version"] + 2)


def test_undo_right_after_a_nudge_is_not_a_conflict(map_page, api):
    """Ctrl+Z during the nudge debounce sends the nudge, then undoes it (edits are queued)."""
    mp = map_page
    t0 = _trav(api)
    idx = _diamonds(t0)[1]
    mp.select(idx)
    mp.page.locator("#map").focus()
    mp.page.keyboard.press("ArrowDown")
    mp.page.keyboard.press("Control+Z")
    _wait_version(mp, t0["version"] + 2)
    assert mp.page.locator("#message").is_hidden(), mp.page.locator("#message").inner_text()
    t1 = _trav(api)
    assert t1["anchors"] == t0["anchors"]
    kinds = [h["kind"] for h in api.get("/api/history").json()[-2:]]
    assert kinds == ["move", "undo"], kinds
