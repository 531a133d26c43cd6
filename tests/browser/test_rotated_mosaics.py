"""Rotated mosaics (issue 13 item 3): a correction that carries a heading turns the location's
mosaic about it by ``heading_deg - reported heading`` (``GET /api/traverse``
``mosaic_rotations``); the page draws it turned, left out of the server's culling.  The pixels
of the mosaics' canvas are compared with the fixture mosaic's own pixels turned about the
location (tests/browser/fixture_project.py ``mosaic_array``)."""

from __future__ import annotations

import numpy as np
import pytest

from rovermap.overlay import DEFAULT_GRID

pytestmark = pytest.mark.browser

# RGBA of the mosaics' canvas under site points arg (it is drawn with a margin and shown
# moved: web/src/retained.js)
RGBA = ("arg.map((p) => { const c = rm.mosaics.canvas;"
        " const q = rm.mosaics.retained.pixel(rm.map.getPixelFromCoordinate(p));"
        " return Array.from(c.getContext('2d').getImageData(Math.round(q[0]), Math.round(q[1]),"
        " 1, 1).data); })")

TURN = 30.0  # degrees clockwise: far more than the demo's 5, for a clear pixel test


def _fixture():
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "rovermap_browser_fixture_r", Path(__file__).parent / "fixture_project.py")
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _turn(p: np.ndarray, c: np.ndarray, deg: float) -> np.ndarray:
    """Points p turned deg degrees clockwise about c (site frame, y north)."""
    t = np.radians(deg)
    d = p - c
    return c + np.stack([d[:, 0] * np.cos(t) + d[:, 1] * np.sin(t),
                         -d[:, 0] * np.sin(t) + d[:, 1] * np.cos(t)], axis=1)


def _mosaic_value(img: np.ndarray, p: np.ndarray, loc: np.ndarray, res: float) -> np.ndarray:
    """The fixture mosaic's grey value at site points p, the mosaic unrotated at loc."""
    n = img.shape[0]
    col = np.floor((p[:, 0] - (loc[0] - n * res / 2)) / res).astype(int)
    row = np.floor(((loc[1] + n * res / 2) - p[:, 1]) / res).astype(int)
    return img[np.clip(row, 0, n - 1), np.clip(col, 0, n - 1), 0].astype(float)


def _edit(api, path, body):
    v = api.get("/api/traverse").json()["version"]
    r = api.post(path, json={**body, "base_version": v})
    assert r.status_code == 200, r.text
    return r.json()["version"]


def _wait_version(mp, version):
    mp.page.wait_for_function(f"() => window.rovermap.sync.version >= {version}", timeout=5000)
    mp.settle()


def test_a_mosaic_with_a_heading_correction_is_drawn_turned(map_page, api):
    mp = map_page
    fx = _fixture()
    idx = api.get("/api/mosaics").json()[0]["point"]
    t = api.get("/api/traverse").json()
    loc = np.array([t["corrected"][2 * idx], t["corrected"][2 * idx + 1]])
    assert str(idx) not in t["mosaic_rotations"]
    # the traverse's reported heading there: a move with heading 0 gives rotation -h0
    _edit(api, "/api/corrections", {"point": idx, "x": loc[0], "y": loc[1], "heading_deg": 0})
    r0 = api.get("/api/traverse").json()["mosaic_rotations"][str(idx)]
    v = _edit(api, "/api/corrections", {"point": idx, "x": loc[0], "y": loc[1],
                                        "heading_deg": (TURN - r0) % 360})
    try:
        t = api.get("/api/traverse").json()
        assert t["mosaic_rotations"][str(idx)] == pytest.approx(TURN, abs=1e-3)
        # the server's plans leave it out (culling works on axis-aligned footprints)
        z = 13
        gx, gy = DEFAULT_GRID.tile_at(z, loc[0] + 5, loc[1] + 5)
        plan = api.get(f"/api/overlay?z={z}&x={gx}&y={gy}").json()
        assert idx not in {p["point"] for p in plan["tiles"]}
        _wait_version(mp, v)
        assert mp.js("rm.mosaics.byPoint.get(arg).rotation", idx) == pytest.approx(TURN)
        mp.set_view(loc.tolist(), 400)
        assert idx in {d["point"] for d in mp.js("rm.mosaics.drawn")}
        # sample the ring 2..12 m round the location (inside the 14 m disc, off its hole)
        rng = np.random.default_rng(3)
        a = rng.uniform(0, 2 * np.pi, 200)
        rad = rng.uniform(2.0, 12.0, 200)
        q = loc + np.stack([rad * np.cos(a), rad * np.sin(a)], axis=1)
        got = np.array(mp.js(RGBA, q.tolist()), dtype=float)
        # opaque everywhere: no see-through seams between the turned tiles
        assert (got[:, 3] == 255).all(), (got[got[:, 3] < 255], q[got[:, 3] < 255] - loc)
        img = fx.mosaic_array()
        turned = _mosaic_value(img, _turn(q, loc, -TURN), loc, fx.MOSAIC_RES)
        flat = _mosaic_value(img, q, loc, fx.MOSAIC_RES)
        err_turned = np.median(np.abs(got[:, 0] - turned))
        err_flat = np.median(np.abs(got[:, 0] - flat))
        assert err_turned <= 6, (err_turned, err_flat)
        assert err_flat >= 20, (err_turned, err_flat)
        mp.shot("mosaic-rotated")
    finally:
        _edit(api, "/api/undo", {})
        _edit(api, "/api/undo", {})
    _wait_version(mp, v + 2)
    assert mp.js("rm.mosaics.byPoint.get(arg).rotation", idx) == 0
    got = np.array(mp.js(RGBA, q.tolist()), dtype=float)
    flat = _mosaic_value(fx.mosaic_array(), q, loc, fx.MOSAIC_RES)
    assert np.median(np.abs(got[:, 0] - flat)) <= 6
