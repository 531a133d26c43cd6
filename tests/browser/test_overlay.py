"""Dynamic overlaying in the browser (paper III.C, issue 5).

A copy of the browser tests' project gets 16 heavily overlapping synthetic mosaics around one
spot: four identical discs stacked (the lower three fully hidden), eight discs on a 10 m ring
and four partial sectors on top.  The page is viewed at two zooms with culling on (the server's
plans, ``GET /api/overlay``) and off (``?overlay=off``), recording every request:

* no mosaic tile outside the plans of the map tiles in view is ever requested;
* culling fetches fewer tiles than ``overlay=off``;
* the two pictures (basemap hidden) differ in at most 0.5 % of pixels;
* bringing a hidden mosaic to the front (details panel) fetches its tiles and changes the
  picture; sending it back restores it.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import math
import shutil
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import numpy as np
import pytest
from tests.conftest import running_server

from rovermap import corrections
from rovermap.overlay import DEFAULT_GRID
from rovermap.project import Project

pytestmark = pytest.mark.browser

HERE = Path(__file__).resolve().parent


def _load(name: str, file: str) -> Any:
    spec = importlib.util.spec_from_file_location(name, HERE / file)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


CONF = _load("rovermap_browser_conf_ov", "conftest.py")
FIX = _load("rovermap_browser_fixture_ov", "fixture_project.py")

RES = 0.05
SIDE = 30.0
POINTS = list(range(120, 136))  # 16 traverse points (any: extents are relative to them)
PREFIX = "mosaic-ov-"


def _sector_mask(n: int, a0: float | None = None, a1: float | None = None) -> np.ndarray:
    r, c = np.mgrid[0:n, 0:n]
    d = np.hypot(r - n / 2 + 0.5, c - n / 2 + 0.5) * RES
    ok = (d < 14.0) & (d > 0.6)
    if a0 is not None and a1 is not None:
        az = np.degrees(np.arctan2(c - n / 2 + 0.5, n / 2 - 0.5 - r)) % 360  # from north
        ok &= (az >= a0) & (az < a1)
    return ok


def _texture(n: int, k: int) -> np.ndarray:
    r, c = np.mgrid[0:n, 0:n].astype(np.float32)
    v = 0.5 + 0.4 * np.sin(r / (5.0 + k) + k) * np.cos(c / (4.0 + 0.5 * k))
    rgb = np.stack([v * (60 + 12 * k), v * (230 - 11 * k), v * (90 + (37 * k) % 140)], -1)
    return np.clip(rgb, 0, 255).astype(np.uint8)


def add_overlapping(root: Path, centre_point: int) -> dict[str, Any]:
    """Add the 16 overlapping mosaics (module docstring) around ``centre_point``'s position."""
    p = Project(root, create=False)
    trav = p.traverse()
    assert trav is not None
    pos = corrections.corrected_positions(trav.xy, corrections.state(p).anchors)
    cx, cy = (float(v) for v in pos[centre_point])
    n = int(SIDE / RES)
    full = _sector_mask(n)
    layout: list[tuple[float, float, np.ndarray]] = []
    layout += [(0.0, 0.0, full)] * 4                                  # stacked, 3 hidden
    for j in range(8):                                                # ring
        a = 2 * math.pi * j / 8
        layout.append((10 * math.cos(a), 10 * math.sin(a), full))
    for a0, a1 in ((0, 90), (90, 180), (180, 270), (300, 360)):      # sectors on top
        layout.append((0.0, 0.0, _sector_mask(n, a0, a1)))
    for k, (point, (ox, oy, mask)) in enumerate(zip(POINTS, layout, strict=True)):
        img = np.zeros((n, n, 4), np.uint8)
        img[..., :3] = _texture(n, k)
        img[..., 3] = np.where(mask, 255, 0)
        px, py = (float(v) for v in pos[point])
        dx, dy = cx + ox - px, cy + oy - py  # extent relative to the location
        h = SIDE / 2
        info = FIX.write_pyramid(p.tiles_dir / f"{PREFIX}{point}", img, res=RES,
                                 extent=[dx - h, dy - h, dx + h, dy + h])
        p.add_mosaic(point, f"{PREFIX}{point}", f"navcam/{point}/dem.tif", info)
    p.close()
    return {"centre": [cx, cy], "stacked": POINTS[:4], "points": POINTS}


def _copy_project(src: Path, dest: Path) -> None:
    shutil.copytree(src, dest, ignore=shutil.ignore_patterns("rovermap.sqlite*"))
    with sqlite3.connect(src / "rovermap.sqlite") as a, \
            sqlite3.connect(dest / "rovermap.sqlite") as b:
        a.backup(b)
    b.close()
    a.close()


def _serve(root: Path) -> contextlib.AbstractContextManager[str]:
    return running_server(root, env={"ROVERMAP_WEB_DIR": str(CONF.REPO / "web")},
                          log=root.parent / "server-overlay.log")


@pytest.fixture(scope="module")
def overlap(project_dir: Path, server: str, tmp_path_factory: pytest.TempPathFactory
            ) -> Iterator[dict[str, Any]]:
    root = tmp_path_factory.mktemp("overlay") / "data"
    _copy_project(project_dir, root)
    layout = add_overlapping(root, 138)
    with _serve(root) as base:
        yield {**layout, "base": base}


def _open(browser: Any, base: str, query: str = "") -> tuple[Any, Any, dict[str, list]]:
    ctx = browser.new_context(viewport=CONF.VIEWPORT)
    page = ctx.new_page()
    rec: dict[str, list] = {"tiles": [], "plans": [], "plan_requests": []}

    def on_request(req: Any) -> None:
        path = urlparse(req.url).path
        if path.startswith(f"/tiles/{PREFIX}"):
            rec["tiles"].append(path)
        elif path == "/api/overlay":
            rec["plan_requests"].append(urlparse(req.url).query)

    def on_response(resp: Any) -> None:
        if urlparse(resp.url).path == "/api/overlay" and resp.ok:
            with contextlib.suppress(Exception):
                rec["plans"].append(resp.json())

    page.on("request", on_request)
    page.on("response", on_response)
    mp = CONF.MapPage(page, base)
    page.goto(base + "/" + query)
    page.wait_for_selector("body[data-ready=true]", timeout=15000)
    # the basemap and DEM hidden: the picture is the mosaics (and the traverse)
    mp.js("([...rm.byId.values()].forEach(l => l.setVisible(false)), true)")
    mp.settle()
    return ctx, mp, rec


def _picture(mp: Any) -> np.ndarray:
    from PIL import Image

    mp.settle(150)
    mp.settle()
    png = mp.page.locator("#map").screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int16)


def _map_tiles_in_view(mp: Any) -> list[tuple[int, int, int]]:
    ext, res = mp.js("[rm.view.calculateExtent(rm.map.getSize()), rm.view.getResolution()]")
    z = min(20, max(0, round(math.log2(DEFAULT_GRID.res0 / res))))
    x0, x1, y0, y1 = DEFAULT_GRID.tile_range(z, tuple(ext))
    return [(z, x, y) for y in range(y0, y1 + 1) for x in range(x0, x1 + 1)]


def _differ(a: np.ndarray, b: np.ndarray) -> float:
    return float((np.abs(a - b).max(-1) > 8).mean())


VIEWS = (50, 400)


def test_culling_fetches_only_planned_tiles_and_draws_the_same(browser, overlap, api):
    import httpx

    base, centre = overlap["base"], overlap["centre"]
    runs = {}
    for mode, query in (("on", ""), ("off", "?overlay=off")):
        ctx, mp, rec = _open(browser, base, query)
        try:
            pics, tiles_in_view = [], set()
            for pct in VIEWS:
                mp.set_view(centre, pct)
                pics.append(_picture(mp))
                tiles_in_view.update(_map_tiles_in_view(mp))
                assert mp.js("rm.mosaics.drawn.length") > 0, (mode, pct)
            assert mp.js("rm.mosaics.plans.errors") == 0
            runs[mode] = {"pics": pics, "rec": rec, "in_view": tiles_in_view,
                          "culling": mp.js("rm.mosaics.culling")}
            assert not mp.errors, mp.errors
        finally:
            ctx.close()
    on, off = runs["on"], runs["off"]
    assert on["culling"] is True and off["culling"] is False
    assert not off["rec"]["plan_requests"], "overlay=off asks for no plans"
    # at most one plan request per map tile (one version throughout)
    assert len(on["rec"]["plan_requests"]) == len(set(on["rec"]["plan_requests"]))
    # every mosaic tile requested is in the server's plan of a map tile in view
    with httpx.Client(base_url=base, timeout=10) as c:
        planned = set()
        for z, x, y in sorted(on["in_view"]):
            plan = c.get("/api/overlay", params={"z": z, "x": x, "y": y}).json()
            planned.update(t["url"] for t in plan["tiles"])
    got = set(on["rec"]["tiles"])
    assert got, "mosaic tiles were fetched"
    assert got <= planned, f"tiles outside the plans: {sorted(got - planned)[:10]}"
    assert got <= {t["url"] for p in on["rec"]["plans"] for t in p["tiles"]}
    # fewer tiles than drawing everything, and no tile of a fully hidden mosaic
    n_on, n_off = len(got), len(set(off["rec"]["tiles"]))
    assert n_on < n_off, (n_on, n_off)
    hidden = overlap["stacked"][:3]
    assert not [u for u in got if any(u.startswith(f"/tiles/{PREFIX}{p}/") for p in hidden)]
    assert {u.split("/")[2] for u in off["rec"]["tiles"]} >= {f"{PREFIX}{p}" for p in hidden}
    # the same picture within 0.5 % of pixels
    for pct, a, b in zip(VIEWS, on["pics"], off["pics"], strict=True):
        frac = _differ(a, b)
        assert frac <= 0.005, (pct, frac)
    print(f"\noverlay browser: culled {n_on} tiles, overlay=off {n_off} "
          f"({n_off / n_on:.2f}x), plans {len(on['rec']['plan_requests'])}, differing pixels "
          + ", ".join(f"{pct} %: {_differ(a, b):.4%}" for pct, a, b in
                      zip(VIEWS, on["pics"], off["pics"], strict=True)))


def _reorder(mp: Any, point: int, where: str) -> None:
    """Bring a location's mosaic to the front or send it back (its details panel's button)
    and wait for the new mosaic list to be drawn."""
    key = mp.js("rm.mosaics.listKey")
    mp.js("(rm.select(arg), true)", point)
    mp.page.wait_for_selector(f"#details[data-idx='{point}'] .d-{where}")
    mp.page.click(f"#details .d-{where}")
    mp.page.wait_for_function("k => window.rovermap.mosaics.listKey !== k", arg=key)
    mp.settle()
    mp.js("(rm.select(-1), true)")


def test_bring_to_front_changes_what_is_drawn(browser, overlap):
    base, centre = overlap["base"], overlap["centre"]
    bottom = overlap["stacked"][0]
    ctx, mp, rec = _open(browser, base)
    try:
        mp.set_view(centre, 400)
        before = _picture(mp)
        mine = [u for u in rec["tiles"] if u.startswith(f"/tiles/{PREFIX}{bottom}/")]
        assert not mine, "a fully hidden mosaic is not fetched"
        _reorder(mp, bottom, "front")
        after = _picture(mp)
        mine = [u for u in rec["tiles"] if u.startswith(f"/tiles/{PREFIX}{bottom}/")]
        assert mine, "brought to the front, its tiles are fetched"
        assert bottom in {d["point"] for d in mp.js("rm.mosaics.drawn")}
        assert _differ(before, after) > 0.02, _differ(before, after)
        mp.shot("overlay-brought-to-front")
        # and back: the first picture again
        _reorder(mp, bottom, "back")
        again = _picture(mp)
        assert _differ(before, again) <= 0.005
        assert bottom not in {d["point"] for d in mp.js("rm.mosaics.drawn")}
        assert not mp.errors, mp.errors
    finally:
        ctx.close()


def test_dragged_mosaic_uncovers_what_it_hid(browser, overlap):
    """While a location is dragged its mosaic is drawn half transparent on top by the page;
    the plans are asked for without it (``&without=``), so a mosaic it hid shows through and
    its tiles are fetched; cancelling the drag restores the first plans."""
    import httpx

    base, centre = overlap["base"], overlap["centre"]
    ctx, mp, rec = _open(browser, base)
    try:
        mp.set_view(centre, 400)
        drawn = {d["point"] for d in mp.js("rm.mosaics.drawn")}
        # a drawn mosaic P hiding tiles of others in a map tile in view (the server says)
        ours = set(overlap["points"])
        planned: set[str] = set()
        pick = None
        with httpx.Client(base_url=base, timeout=10) as c:
            plans = {}
            for z, x, y in _map_tiles_in_view(mp):
                q = {"z": z, "x": x, "y": y}
                plans[(z, x, y)] = c.get("/api/overlay", params=q).json()["tiles"]
                planned |= {t["url"] for t in plans[(z, x, y)]}
            for (z, x, y), tiles in plans.items():
                for p in sorted({t["point"] for t in tiles} & ours):
                    w = c.get("/api/overlay", params={"z": z, "x": x, "y": y, "without": p})
                    new = {t["url"] for t in w.json()["tiles"]
                           if t["url"].startswith(f"/tiles/{PREFIX}")} - planned
                    if new:
                        pick = (p, new)
                        break
                if pick:
                    break
        assert pick, "the layout has a mosaic hiding others"
        p, uncovered = pick
        assert not uncovered & set(rec["tiles"])
        # a drag of P 8 m east, as the drag interaction does it (drag.js, main.js)
        mp.js("""(rm.select(arg), rm.rebender.begin(arg), rm.mosaics.dragging(arg, true),
                  rm.rebender.moveTo(rm.traverse.position(arg)[0] + 8,
                                     rm.traverse.position(arg)[1]), true)""", p)
        mp.page.wait_for_function(
            "(u) => window.rovermap.mosaics.drawn.some(d => u.includes(d.url))",
            arg=sorted(uncovered), timeout=10000)
        mp.settle()
        assert any(f"without={p}" in q for q in rec["plan_requests"])
        assert uncovered & set(rec["tiles"]), "the tiles under the dragged mosaic are fetched"
        assert mp.js("rm.mosaics.layerOf(arg).getOpacity()", p) < 1
        mp.js("(rm.rebender.cancel(), rm.mosaics.dragging(-1, false), rm.select(-1), true)")
        mp.settle()
        assert {d["point"] for d in mp.js("rm.mosaics.drawn")} == drawn
        assert not uncovered & {d["url"] for d in mp.js("rm.mosaics.drawn")}
        assert not mp.errors, mp.errors
    finally:
        ctx.close()


def test_a_pan_moves_the_last_picture_which_matches_a_redraw(browser, overlap):
    """Over the overlapping mosaics, a pan within the margin draws neither the mosaics nor the
    traverse again (web/src/retained.js: their canvases are moved by a CSS transform), and
    what the screen shows then is what drawing them again shows."""
    ctx, mp, _ = _open(browser, overlap["base"])
    try:
        mp.set_view(overlap["centre"], 400)
        # the map's own pixels only: controls (overview, scale bar) hidden
        mp.js("(document.querySelectorAll('#map .ol-overlaycontainer-stopevent')"
              ".forEach(e => { e.style.visibility = 'hidden'; }), true)")
        before = _picture(mp)
        counts = "[rm.mosaics.retained.redrawn, rm.traverse.path.retained.redrawn]"
        drawn0 = mp.js(counts)
        reused0 = mp.js("rm.mosaics.retained.reused")
        # 37 px east and 23 px south, whole pixels as a mouse drag moves the view
        mp.js("""(rm.view.setCenter([rm.view.getCenter()[0] + 37 * rm.view.getResolution(),
                                     rm.view.getCenter()[1] - 23 * rm.view.getResolution()]),
                 true)""")
        moved = _picture(mp)
        assert mp.js(counts) == drawn0, "a pan within the margin draws nothing again"
        assert mp.js("rm.mosaics.retained.reused") > reused0
        assert mp.js("rm.mosaics.canvas.style.transform") == "translate(-37px, -23px)"
        # the moved picture is the old one shifted, where both show the same ground
        h, w = before.shape[:2]
        assert _differ(moved[: h - 23, : w - 37], before[23:, 37:]) < 0.001
        # and it is what a redraw draws
        mp.js("(rm.mosaics.changed(), rm.traverse.path.changed(), true)")
        again = _picture(mp)
        assert [b > a for a, b in zip(drawn0, mp.js(counts), strict=True)] == [True, True]
        assert _differ(moved, again) < 0.001
        assert (np.abs(moved - before).max(-1) > 8).mean() > 0.05, "the view did move"
        assert not mp.errors, mp.errors
    finally:
        ctx.close()


def _same_within_a_pixel(a: np.ndarray, b: np.ndarray) -> float:
    """Share of pixels of ``a`` with no pixel of ``b`` within one pixel (3 x 3) that matches
    (every channel within 8)."""
    h, w = a.shape[:2]
    best = np.full((h - 2, w - 2), 255, np.int16)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            d = np.abs(a[1:-1, 1:-1] - b[dy:dy + h - 2, dx:dx + w - 2]).max(-1)
            best = np.minimum(best, d)
    return float((best > 8).mean())


def test_mosaics_moved_by_a_drag_are_drawn_where_they_are(browser, overlap):
    """While a location is dragged, the mosaics the fabric stretch moves are drawn from
    per-mosaic sprites moved to their current places (mosaics.js drawSprites_): the picture
    is the one drawing their tiles one by one gives, to within a pixel."""
    ctx, mp, _ = _open(browser, overlap["base"])
    try:
        mp.set_view(overlap["centre"], 100)
        mp.js("(document.querySelectorAll('#map .ol-overlaycontainer-stopevent')"
              ".forEach(e => { e.style.visibility = 'hidden'; }), true)")
        pts = overlap["points"]
        shift = "arg.map(q => rm.mosaics.byPoint.get(q).grid.shift)"
        before = np.array(mp.js(shift, pts))
        # the first location with a mosaic dragged 6 m east, 4 m north: the others between
        # its corrected neighbours follow it
        p = pts[0]
        start = mp.js("rm.traverse.position(arg)", p)
        mp.js("(rm.select(arg), rm.rebender.begin(arg), rm.mosaics.dragging(arg, true), true)", p)
        mp.js("(rm.rebender.moveTo(arg[0] + 3, arg[1] + 2), true)", start)
        mp.settle(200)  # the sprites are made here ...
        made = mp.js("rm.mosaics.retained.redrawn")
        mp.js("(rm.rebender.moveTo(arg[0] + 6, arg[1] + 4), true)", start)
        mp.settle(200)  # ... and moved here
        assert mp.js("rm.mosaics.retained.redrawn") == made  # drawn without a margin
        after = np.array(mp.js(shift, pts))
        moved = np.hypot(*(after - before).T) > 0.2
        assert moved[1:].sum() >= 3, "other mosaics move with the dragged location"
        assert mp.js("rm.mosaics.sprites.size") >= 3
        sprites = _picture(mp)
        mp.js("(rm.mosaics.sprited = false, rm.mosaics.changed(), true)")
        direct = _picture(mp)
        assert mp.js("rm.mosaics.drawn.length") > 0
        assert _same_within_a_pixel(sprites, direct) < 0.001
        assert _same_within_a_pixel(direct, sprites) < 0.001
        mp.js("(rm.mosaics.sprited = true, rm.rebender.cancel(), rm.mosaics.dragging(-1, false),"
              " rm.select(-1), true)")
        mp.settle()
        assert mp.js("rm.mosaics.sprites.size") == 0
        assert not mp.errors, mp.errors
    finally:
        ctx.close()
