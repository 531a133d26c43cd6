"""Navcam mosaics on the map (paper II, issue 4): drawn from 50 % zoom at the level the zoom
needs, centred on the location's corrected position, moving live (and half transparent) while
the location is dragged, and "Show only this mosaic".  Pixels are read from the mosaics'
canvas (``rm.mosaics.canvas``), which holds nothing but the mosaics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovermap.overlay import DEFAULT_GRID
from rovermap.overlay.index import choose_level

pytestmark = pytest.mark.browser

# the canvas is drawn with a margin and shown moved (web/src/retained.js): its pixel under px
ALPHA = ("(() => { const c = rm.mosaics.canvas; const px = rm.map.getPixelFromCoordinate(arg);"
         " const q = rm.mosaics.retained.pixel(px);"
         " return c.getContext('2d').getImageData(Math.round(q[0]), Math.round(q[1]),"
         " 1, 1).data[3]; })()")


def _trav(api):
    return api.get("/api/traverse").json()


def _pos(api, idx):
    c = _trav(api)["corrected"]
    return [c[2 * idx], c[2 * idx + 1]]


def _wait_version(mp, version):
    mp.page.wait_for_function(f"() => window.rovermap.sync.version >= {version}", timeout=5000)
    mp.settle()


def _away(api, mosaics, idx):
    """Unit vector from the other mosaics' centroid to location idx."""
    me = np.array(_pos(api, idx))
    others = np.array([_pos(api, m["point"]) for m in mosaics if m["point"] != idx])
    v = me - others.mean(0)
    return v / np.linalg.norm(v)


def _levels(mp, point):
    return {int(d["url"].split("/")[-3]) for d in mp.js("rm.mosaics.drawn")
            if d["point"] == point}


def test_mosaics_from_50_percent_at_the_level_needed(map_page, api):
    mp = map_page
    mosaics = api.get("/api/mosaics").json()
    m = mosaics[0]
    idx = m["point"]
    pos = mp.js("rm.traverse.position(arg)", idx)
    inside = [pos[0] + 5.0, pos[1]]
    mp.set_view(pos, 40)
    assert mp.js("rm.mosaics.drawn.length") == 0
    assert not mp.js("rm.mosaics.layer.isVisible(rm.view)")
    for pct in (50, 100, 400):
        mp.set_view(pos, pct)
        assert mp.js("rm.mosaics.drawn.length") > 0, pct
        assert mp.js(ALPHA, inside) == 255, pct
        # one level, the one the zoom needs (as the server's plans choose it)
        res = mp.js("rm.view.getResolution()")
        gz = round(math.log2(DEFAULT_GRID.res0 / res))
        assert _levels(mp, idx) == {choose_level(m["info"], DEFAULT_GRID.resolution(gz))}, pct
    mp.shot("mosaics-400")
    # centred on the location's corrected position
    assert mp.js("rm.mosaics.byPoint.get(arg).grid.shift", idx) == pytest.approx(pos)


def test_dragged_mosaic_moves_live_and_is_see_through(map_page, api):
    mp = map_page
    mosaics = api.get("/api/mosaics").json()
    idx = mosaics[0]["point"]
    t0 = _trav(api)
    pos = mp.select(idx, 200)
    u = _away(api, mosaics, idx)
    probe = [pos[0] + 14.3 * u[0], pos[1] + 14.3 * u[1]]   # just outside the 14 m disc
    near = [pos[0] + 5 * u[0], pos[1] + 5 * u[1]]
    assert mp.js(ALPHA, probe) == 0
    assert mp.js(ALPHA, near) == 255
    px, py = mp.pixel_of(*pos)
    res = mp.js("rm.view.getResolution()")
    rebends = mp.js("rm.rebender.count")  # a counter of the shared page's life: put it back
    step = 3.0 / res / 10  # 3 m in 10 moves, away from the others
    page = mp.page
    page.mouse.move(px, py)
    page.mouse.down()
    for k in range(1, 11):
        page.mouse.move(px + u[0] * step * k, py - u[1] * step * k)
    mp.frames(3)
    live = mp.js("rm.traverse.position(arg)", idx)
    assert np.hypot(live[0] - pos[0], live[1] - pos[1]) == pytest.approx(3.0, abs=0.2)
    assert mp.js("rm.mosaics.byPoint.get(arg).grid.shift", idx) == pytest.approx(live)
    assert mp.js("rm.mosaics.layerOf(arg).getOpacity()", idx) == 0.5
    a = mp.js(ALPHA, probe)  # now inside the moved disc, drawn half transparent
    assert 100 <= a <= 160, a
    assert 100 <= mp.js(ALPHA, near) <= 160
    mp.shot("mosaic-dragging")
    page.mouse.up()
    _wait_version(mp, t0["version"] + 1)
    assert mp.js("rm.mosaics.layerOf(arg).getOpacity()", idx) == 1
    assert mp.js(ALPHA, probe) == 255  # dropped: opaque at its new place
    page.click("#undo")
    _wait_version(mp, t0["version"] + 2)
    assert mp.js(ALPHA, probe) == 0
    mp.js("(rm.rebender.count = arg, true)", rebends)


def test_show_only_this_mosaic(map_page, api):
    mp = map_page
    mosaics = api.get("/api/mosaics").json()
    points = sorted(m["point"] for m in mosaics)
    idx = points[1]
    mp.select(idx, 50)
    mp.settle()
    drawn = lambda: sorted({d["point"] for d in mp.js("rm.mosaics.drawn")})  # noqa: E731
    assert drawn() == points
    assert mp.page.locator("#details .d-front").inner_text() == "Bring to front"
    assert mp.page.locator("#details .d-back").inner_text() == "Send to back"
    mp.page.check("#details .d-only")
    mp.settle()
    assert drawn() == [idx]
    me = np.array(mp.js("rm.traverse.position(arg)", idx))
    probes = []
    for p in points:
        if p != idx:
            q = np.array(mp.js("rm.traverse.position(arg)", p))
            u = (q - me) / np.linalg.norm(q - me)
            probe = q + 5 * u  # inside the other mosaic, away from this one
            if np.linalg.norm(probe - me) > 14.5:
                probes.append(probe.tolist())
    assert probes
    assert [mp.js(ALPHA, pr) for pr in probes] == [0] * len(probes)
    mp.shot("mosaic-show-only")
    mp.page.uncheck("#details .d-only")
    mp.settle()
    assert drawn() == points
    assert [mp.js(ALPHA, pr) for pr in probes] == [255] * len(probes)


# -- the real demo: drag a mosaic from its reported to its true position ------------------------
def _load(name, file):
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(name, Path(__file__).parent / file)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def demo_server(tmp_path_factory, browser):
    pytest.importorskip("rovermap.navcam")
    from rovermap.demo.site import build_demo

    # the same build as tests/demo/test_alignment.py (build_demo skips what is done)
    root = tmp_path_factory.getbasetemp() / "demo-navcam" / "data"
    root.parent.mkdir(parents=True, exist_ok=True)
    build_demo(root, size=1024, seed=0, progress=False, navcam=3).close()
    with _load("rovermap_browser_overlay_m", "test_overlay.py")._serve(root) as base:
        yield root, base


def test_drag_a_demo_mosaic_to_its_true_position(browser, demo_server):
    """Paper II, Fig. 4: the mosaic at its reported position misses the basemap's features;
    dragged (diamond, mouse) onto the true position it matches them.  Screenshots before,
    during and after; the aligned one is also docs/mosaic_aligned.png with
    ROVERMAP_UPDATE_DOCS=1."""
    import os
    import shutil

    from rovermap.demo import truth

    conf = _load("rovermap_browser_conf_m", "conftest.py")
    root, base = demo_server
    t = truth(root)
    idx = int(t["navcam_idx"][0])
    true_xy = [float(v) for v in t["true_xy"][idx]]
    ctx = browser.new_context(viewport=conf.VIEWPORT)
    try:
        mp = conf.MapPage(ctx.new_page(), base).open()
        assert idx in [m["point"] for m in mp.js("rm.api.getMosaics()")]
        pos = mp.js("rm.traverse.position(arg)", idx)
        mid = [(pos[0] + true_xy[0]) / 2, (pos[1] + true_xy[1]) / 2]
        mp.set_view(mid, 800)
        mp.settle()
        mp.shot("demo-mosaic-reported")
        px, py = mp.pixel_of(*pos)
        tx, ty = mp.pixel_of(*true_xy)
        mp.page.mouse.click(px, py)
        mp.page.wait_for_selector(f"#details[data-idx='{idx}']")
        v0 = mp.js("rm.sync.version")
        page = mp.page
        page.mouse.move(px, py)
        page.mouse.down()
        for k in range(1, 21):
            page.mouse.move(px + (tx - px) * k / 20, py + (ty - py) * k / 20)
        mp.frames(3)
        assert mp.js("rm.mosaics.layerOf(arg).getOpacity()", idx) == 0.5
        mp.shot("demo-mosaic-dragging")
        page.mouse.up()
        _wait_version(mp, v0 + 1)
        mp.js("(rm.select(-1), true)")
        mp.settle()
        shot = mp.shot("demo-mosaic-aligned")
        got = mp.js("rm.traverse.position(arg)", idx)
        res = mp.js("rm.view.getResolution()")
        assert np.hypot(got[0] - true_xy[0], got[1] - true_xy[1]) <= 2 * res, (got, true_xy)
        if os.environ.get("ROVERMAP_UPDATE_DOCS") == "1":  # else the tree stays as it was
            shutil.copyfile(shot, conf.REPO / "docs" / "mosaic_aligned.png")
        assert not mp.errors, mp.errors
    finally:
        ctx.close()
