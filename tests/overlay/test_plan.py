"""Overlay plans (rovermap.overlay.plan) on real pyramids and a real project."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from rovermap.errors import InputError
from rovermap.models import Traverse
from rovermap.overlay import (
    MaskStore,
    MosaicIndex,
    PlacedMosaic,
    PlanStats,
    overlay_plan,
    plan_tile,
)
from rovermap.overlay.index import MapGrid
from rovermap.project import Project
from rovermap.server.tiles import TileStore

from .conftest import TS

Make = Callable[..., tuple[Path, dict[str, Any]]]
BOUNDS = (0.0, 0.0, float(TS), float(TS))      # one map tile = the mosaics' single tile


def _full() -> np.ndarray:
    return np.ones((TS, TS), bool)


def _left() -> np.ndarray:
    m = np.zeros((TS, TS), bool)
    m[:, : TS // 2] = True
    return m


def _plan(ms: list[PlacedMosaic], **kw: Any) -> list[tuple[int, int, int, int]]:
    return plan_tile(MosaicIndex(ms), MaskStore(), BOUNDS, 1.0, tile_size=TS, **kw)


def test_fully_hidden_tile_skipped(one_tile_mosaic: Make) -> None:
    da, ia = one_tile_mosaic("a", _left())
    db, ib = one_tile_mosaic("b", _full())
    ms = [PlacedMosaic(1, "a", ia, 0, (0.0, 0.0), da), PlacedMosaic(2, "b", ib, 1, (0.0, 0.0), db)]
    st = PlanStats()
    assert _plan(ms, stats=st) == [(2, 0, 0, 0)]
    assert st.candidates == 2 and st.done_early
    assert _plan(ms, cull=False) == [(1, 0, 0, 0), (2, 0, 0, 0)]


def test_reordering_changes_the_plan(one_tile_mosaic: Make) -> None:
    da, ia = one_tile_mosaic("a", _left())
    db, ib = one_tile_mosaic("b", _full())
    # b at the bottom now: a (on top) covers the left half, b adds the right half
    ms = [PlacedMosaic(1, "a", ia, 1, (0.0, 0.0), da), PlacedMosaic(2, "b", ib, 0, (0.0, 0.0), db)]
    assert _plan(ms) == [(2, 0, 0, 0), (1, 0, 0, 0)]


def test_offset_mosaic_adding_area_is_drawn(one_tile_mosaic: Make) -> None:
    da, ia = one_tile_mosaic("a", _full())
    ms = [PlacedMosaic(1, "a", ia, 0, (TS / 2, 0.0), da),     # under, shifted half a tile east
          PlacedMosaic(2, "a2", ia, 1, (0.0, 0.0), da)]
    assert _plan(ms) == [(2, 0, 0, 0)]                       # east half beyond the map tile
    ms[0] = PlacedMosaic(1, "a", ia, 0, (-TS / 2, 0.0), da)
    ms[1] = PlacedMosaic(2, "a2", ia, 1, (TS / 2, 0.0), da)
    assert _plan(ms) == [(1, 0, 0, 0), (2, 0, 0, 0)]         # each brings one half


def _project(tmp_path: Path, make: Make) -> tuple[Project, dict[int, tuple[float, float]]]:
    proj = Project(tmp_path / "data")
    masks = {0: _left(), 1: _full(), 2: _full()}
    pos = {0: (0.0, 0.0), 1: (0.0, 0.0), 2: (40.0, 0.0)}
    proj.set_traverse(Traverse.from_xy([pos[i] for i in range(3)]))
    for p, m in masks.items():
        _, info = make(f"mosaic-{p}", m)
        proj.add_mosaic(p, f"mosaic-{p}", "", info)
    # the fixture wrote under tmp_path/tiles: serve those pyramids from the project's folder
    for p in masks:
        (proj.tiles_dir / f"mosaic-{p}").symlink_to(tmp_path / "tiles" / f"mosaic-{p}")
    return proj, pos


GRID = MapGrid(origin=(0.0, float(TS)), res0=1.0, tile_size=TS)


def test_overlay_plan_cache_reorder_and_drag(tmp_path: Path, one_tile_mosaic: Make) -> None:
    proj, pos = _project(tmp_path, one_tile_mosaic)
    d = overlay_plan(proj, 0, 0, 0, pos, grid=GRID)
    assert [(t["point"], t["z"], t["x"], t["y"]) for t in d["tiles"]] == [(1, 0, 0, 0)]
    # build 0: the fixture's pyramids predate build ids (rovermap.layers.LEGACY_BUILD)
    assert d["tiles"][0]["url"] == "/tiles/mosaic-1/0/0/0/0.png" and not d["cached"]
    # the client can fetch every planned tile (the server's tile path resolves to a file)
    store = TileStore(proj.tiles_dir)
    got = [store.resolve(t["url"]) for t in d["tiles"]]
    assert all(r is not None and Path(r[1]).exists() for r in got)
    assert overlay_plan(proj, 0, 0, 0, pos, grid=GRID)["cached"]
    far = overlay_plan(proj, 0, 2, 0, pos, grid=GRID)           # mosaic 2, 32 m east
    assert [t["point"] for t in far["tiles"]] == [2]

    proj.set_mosaic_order(0, "front")                           # the half mosaic on top
    d = overlay_plan(proj, 0, 0, 0, pos, grid=GRID)
    assert [t["point"] for t in d["tiles"]] == [1, 0] and not d["cached"]
    assert overlay_plan(proj, 0, 2, 0, pos, grid=GRID)["cached"]  # not affected

    pos2 = {**pos, 0: (0.0, 100.0)}                             # drag mosaic 0 far north
    d = overlay_plan(proj, 0, 0, 0, pos2, grid=GRID)
    assert [t["point"] for t in d["tiles"]] == [1] and not d["cached"]
    assert overlay_plan(proj, 0, 2, 0, pos2, grid=GRID)["cached"]


def test_plan_without_the_dragged_mosaic(tmp_path: Path, one_tile_mosaic: Make) -> None:
    """While a location is dragged the page draws its mosaic itself (half transparent, on
    top): the plan asked for "without" it shows what lay under it."""
    proj, pos = _project(tmp_path, one_tile_mosaic)
    proj.set_mosaic_order(0, "front")
    assert [t["point"] for t in overlay_plan(proj, 0, 0, 0, pos, grid=GRID)["tiles"]] == [1, 0]
    proj.set_mosaic_order(1, "front")                           # the full mosaic 1 on top
    d = overlay_plan(proj, 0, 0, 0, pos, grid=GRID)
    assert [t["point"] for t in d["tiles"]] == [1]              # 0 hidden under 1
    w = overlay_plan(proj, 0, 0, 0, pos, grid=GRID, without=1)  # drag 1: 0 shows
    assert [t["point"] for t in w["tiles"]] == [0] and w["without"] == 1 and not w["cached"]
    assert overlay_plan(proj, 0, 0, 0, pos, grid=GRID, without=1)["cached"]
    # the normal plan is untouched and still cached
    d2 = overlay_plan(proj, 0, 0, 0, pos, grid=GRID)
    assert d2["tiles"] == d["tiles"] and d2["cached"]
    # without a location that has no mosaic: the normal plan
    assert overlay_plan(proj, 0, 0, 0, pos, grid=GRID, without=99)["tiles"] == d["tiles"]
    # a moved mosaic makes the "without" plans stale too
    pos2 = {**pos, 0: (0.0, 100.0)}
    assert overlay_plan(proj, 0, 0, 0, pos2, grid=GRID, without=1)["tiles"] == []


def test_overlay_plan_positions_as_array_and_default(tmp_path: Path, one_tile_mosaic: Make
                                                     ) -> None:
    proj, pos = _project(tmp_path, one_tile_mosaic)
    a = overlay_plan(proj, 0, 0, 0, np.array([pos[i] for i in range(3)]), grid=GRID)
    b = overlay_plan(proj, 0, 0, 0, None, grid=GRID)             # the reported traverse
    assert a["tiles"] == b["tiles"] and b["cached"]


def test_mosaic_without_pyramid_is_skipped(tmp_path: Path, one_tile_mosaic: Make) -> None:
    da, ia = one_tile_mosaic("a", _left())
    store = MaskStore()
    ms = [PlacedMosaic(1, "a", ia, 0, (0.0, 0.0), da),
          PlacedMosaic(2, "b", ia, 1, (0.0, 0.0), tmp_path / "not-built-yet")]
    assert plan_tile(MosaicIndex(ms), store, BOUNDS, 1.0, tile_size=TS) == [(1, 0, 0, 0)]
    assert store.missing == {tmp_path / "not-built-yet"}


def test_bad_position_is_an_input_error(tmp_path: Path, one_tile_mosaic: Make) -> None:
    proj, _ = _project(tmp_path, one_tile_mosaic)
    with pytest.raises(InputError, match="position"):
        overlay_plan(proj, 0, 0, 0, {0: "here"}, grid=GRID)  # type: ignore[dict-item]


def test_downlinked_mosaic_invalidates_only_its_tiles(tmp_path: Path, one_tile_mosaic: Make
                                                      ) -> None:
    proj, pos = _project(tmp_path, one_tile_mosaic)
    near = overlay_plan(proj, 0, 0, 0, pos, grid=GRID)
    far = overlay_plan(proj, 0, 2, 0, pos, grid=GRID)
    _, info = one_tile_mosaic("mosaic-3", _full())
    (proj.tiles_dir / "mosaic-3").symlink_to(tmp_path / "tiles" / "mosaic-3")
    proj.add_mosaic(3, "mosaic-3", "", info)                    # on top, over mosaic 2
    pos = {**pos, 3: (40.0, 0.0)}
    again = overlay_plan(proj, 0, 0, 0, pos, grid=GRID)
    assert again["cached"] and again["tiles"] == near["tiles"]
    d = overlay_plan(proj, 0, 2, 0, pos, grid=GRID)
    assert [t["point"] for t in far["tiles"]] == [2]
    assert not d["cached"] and [t["point"] for t in d["tiles"]] == [3]


def test_semi_transparent_top_does_not_hide(one_tile_mosaic: Make) -> None:
    db, ib = one_tile_mosaic("b", _full())
    da, ia = one_tile_mosaic("a", _full())
    top = np.zeros((TS, TS, 4), np.uint8)
    top[...] = (10, 20, 30, 255)
    top[:, : TS // 2, 3] = 128                       # left half only half opaque
    Image.fromarray(top, "RGBA").save(da / "0" / "0" / "0.png")
    ms = [PlacedMosaic(1, "b", ib, 0, (0.0, 0.0), db), PlacedMosaic(2, "a", ia, 1, (0.0, 0.0), da)]
    # b shows through a's left half: both drawn
    assert _plan(ms) == [(1, 0, 0, 0), (2, 0, 0, 0)]


class _Gate:
    """A mask source that holds the first ``tile`` call until released: a slow cold plan."""

    def __init__(self, store: MaskStore) -> None:
        import threading

        self.store = store
        self.entered = threading.Event()
        self.release = threading.Event()
        self.held = False

    def tile(self, m: PlacedMosaic, z: int, x: int, y: int) -> Any:
        if not self.held:
            self.held = True
            self.entered.set()
            assert self.release.wait(30), "the gate was never released"
        return self.store.tile(m, z, x, y)


def test_a_slow_plan_holds_up_nothing_and_a_stale_one_is_not_kept(
        tmp_path: Path, one_tile_mosaic: Make) -> None:
    """While one map tile's plan is being computed, a cached plan is answered and the mosaics
    can change; the plan computed on the old mosaics is returned to its caller but not
    cached: the next call plans on the new ones."""
    import threading

    from rovermap.overlay import Overlay

    proj, pos = _project(tmp_path, one_tile_mosaic)
    gate = _Gate(MaskStore())
    ov = Overlay(proj.tiles_dir, grid=GRID, masks=gate)
    gate.held = True                                   # plan tile (0, 2, 0) normally first
    ov.sync(proj, pos)
    assert [p for p, *_ in ov.plan(0, 2, 0)[0]] == [2]
    gate.held = False
    out: dict[str, Any] = {}
    t = threading.Thread(target=lambda: out.update(plan=ov.plan(0, 0, 0)))
    t.start()
    assert gate.entered.wait(30)
    assert ov.plan(0, 2, 0) == ([(2, 0, 0, 0)], True)  # answered while the slow one runs
    ov.sync(proj, {**pos, 0: (0.0, 100.0), 1: (0.0, 100.0)})  # both mosaics leave tile 0
    gate.release.set()
    t.join(30)
    assert [p for p, *_ in out["plan"][0]] == [1] and not out["plan"][1]  # on the old index
    assert ov.plan(0, 0, 0) == ([], False)             # recomputed, not the stale plan


def test_plans_from_many_threads_equal_serial_ones(tmp_path: Path, one_tile_mosaic: Make
                                                    ) -> None:
    from concurrent.futures import ThreadPoolExecutor

    from rovermap.overlay import Overlay

    proj, pos = _project(tmp_path, one_tile_mosaic)
    tiles = [(0, x, y) for x in range(-1, 4) for y in range(-1, 2)] * 4
    one, many = Overlay(proj.tiles_dir, grid=GRID), Overlay(proj.tiles_dir, grid=GRID)
    serial = [overlay_plan(proj, z, x, y, pos, service=one)["tiles"] for z, x, y in tiles]
    with ThreadPoolExecutor(8) as ex:
        par = list(ex.map(lambda t: overlay_plan(proj, t[0], t[1], t[2], pos,
                                                 service=many)["tiles"], tiles))
    assert par == serial
    assert any(serial)


def test_the_same_plan_asked_for_twice_at_once_is_computed_once(
        tmp_path: Path, one_tile_mosaic: Make, monkeypatch: pytest.MonkeyPatch) -> None:
    import threading

    from rovermap.overlay import Overlay
    from rovermap.overlay import plan as plan_module

    waiting = threading.Event()

    class Seen(threading.Event):
        def wait(self, timeout: float | None = None) -> bool:
            waiting.set()                              # the second asker waits for the first
            return super().wait(timeout)

    real_init = plan_module._Flight.__init__

    def init(self: Any) -> None:
        real_init(self)
        self.done = Seen()

    monkeypatch.setattr(plan_module._Flight, "__init__", init)
    proj, pos = _project(tmp_path, one_tile_mosaic)
    gate = _Gate(MaskStore())
    calls: list[int] = []
    tile = gate.tile

    def counted(m: PlacedMosaic, *a: int) -> Any:
        calls.append(m.point)
        return tile(m, *a)

    gate.tile = counted  # type: ignore[method-assign,assignment]
    ov = Overlay(proj.tiles_dir, grid=GRID, masks=gate)
    ov.sync(proj, pos)
    out: list[Any] = []
    ts = [threading.Thread(target=lambda: out.append(ov.plan(0, 0, 0))) for _ in range(2)]
    ts[0].start()
    assert gate.entered.wait(30)
    ts[1].start()
    assert waiting.wait(30)
    gate.release.set()
    for t in ts:
        t.join(30)
    assert [p for p, *_ in out[0][0]] == [1] and out[0] == out[1] == (out[0][0], False)
    assert calls == [1]                                # mosaic 1 covers the tile: one look
