"""Who owns an :class:`Overlay` (rovermap.overlay.plan): the server's app, or a registry that
holds one per live project object (bounded, dropped with the project) -- never a process-wide
dict that keeps every project's masks and plans forever."""

from __future__ import annotations

import gc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import pytest
from tests.conftest import run_async

from rovermap.models import Traverse
from rovermap.overlay import plan as plan_mod
from rovermap.overlay.cache import build_masks
from rovermap.overlay.plan import Overlay, OverlayServices, overlay_plan, overlay_service
from rovermap.project import Project
from rovermap.server.app import create_app
from rovermap.server.settings import Settings

from .test_plan import GRID, _full

Make = Callable[..., tuple[Path, dict[str, Any]]]


def _project(tmp_path: Path, make: Make) -> Project:
    """A project with one traverse location and its one-tile mosaic."""
    proj = Project(tmp_path / "data")
    proj.set_traverse(Traverse.from_xy([(0.0, 0.0)]))
    _, info = make("mosaic-0", _full())
    proj.add_mosaic(0, "mosaic-0", "", info)
    (proj.tiles_dir / "mosaic-0").symlink_to(tmp_path / "tiles" / "mosaic-0")
    return proj


def test_registry_is_per_project_bounded_and_dropped_with_the_project(
        tmp_path: Path, one_tile_mosaic: Make) -> None:
    reg = OverlayServices(capacity=2)
    proj = _project(tmp_path, one_tile_mosaic)
    a = reg.get(proj, grid=GRID)
    assert reg.get(proj, grid=GRID) is a and len(reg) == 1
    again = Project(tmp_path / "data")  # the same folder opened again: its own overlay
    assert reg.get(again, grid=GRID) is not a and len(reg) == 2
    b, c = reg.get(proj, grid=GRID, erosion=1), reg.get(proj, grid=GRID, erosion=2)
    assert len(reg) == 3                    # two for proj (the capacity), one for again
    assert reg.get(proj, grid=GRID) is not a  # a was the least recently used: dropped
    del b, c
    again.close()
    del again
    gc.collect()
    assert len(reg) == 2                    # the dropped project's overlay went with it
    proj.close()
    del proj, a
    gc.collect()
    assert len(reg) == 0


def test_module_registry_keeps_plans_cached_while_the_project_lives(
        tmp_path: Path, one_tile_mosaic: Make) -> None:
    proj = _project(tmp_path, one_tile_mosaic)
    before = len(plan_mod._SERVICES)
    assert not overlay_plan(proj, 0, 0, 0, grid=GRID)["cached"]
    assert overlay_plan(proj, 0, 0, 0, grid=GRID)["cached"]
    assert overlay_service(proj, grid=GRID) is overlay_service(proj, grid=GRID)
    assert len(plan_mod._SERVICES) == before + 1
    proj.close()
    del proj
    gc.collect()
    assert len(plan_mod._SERVICES) == before


def test_a_given_service_is_used_and_takes_no_settings(tmp_path: Path,
                                                        one_tile_mosaic: Make) -> None:
    proj = _project(tmp_path, one_tile_mosaic)
    mine = Overlay(proj.tiles_dir, grid=GRID)
    before = len(plan_mod._SERVICES)
    d = overlay_plan(proj, 0, 0, 0, service=mine)
    assert [t["point"] for t in d["tiles"]] == [0] and not d["cached"]
    assert overlay_plan(proj, 0, 0, 0, service=mine)["cached"]
    assert mine.cache is not None and len(plan_mod._SERVICES) == before
    with pytest.raises(TypeError, match="settings"):
        overlay_plan(proj, 0, 0, 0, service=mine, erosion=1)
    proj.close()


def _site(app: Any) -> Any:
    """The app's SiteState, through the middlewares wrapping the Starlette app."""
    while not hasattr(app, "state"):
        app = app.app
    return app.state.site


def test_the_server_owns_its_overlay(tmp_path: Path, one_tile_mosaic: Make) -> None:
    _project(tmp_path, one_tile_mosaic).close()
    before = len(plan_mod._SERVICES)
    apps = [create_app(Settings(data=tmp_path / "data")) for _ in range(2)]

    async def run(app: Any) -> list[dict[str, Any]]:
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app),
                                     base_url="http://127.0.0.1") as c:
            out = []
            for _ in range(2):
                r = await c.get("/api/overlay?z=0&x=0&y=0")
                assert r.status_code == 200, r.text
                out.append(r.json())
            return out

    first, second = run_async(run(apps[0]))
    assert not first["cached"] and second["cached"]   # the app's overlay kept the plan
    overlays = [_site(a).overlay() for a in apps]
    assert overlays[0] is _site(apps[0]).overlay() and overlays[0] is not overlays[1]
    assert overlays[0].index.by_point.keys() == {0}
    assert len(plan_mod._SERVICES) == before          # nothing left in the module registry
    for a in apps:
        _site(a).project.close()


def test_preload_in_the_background_and_off_by_environment(
        tmp_path: Path, one_tile_mosaic: Make, monkeypatch: pytest.MonkeyPatch) -> None:
    proj = _project(tmp_path, one_tile_mosaic)
    ov = Overlay(proj.tiles_dir, grid=GRID)
    monkeypatch.setenv("ROVERMAP_OVERLAY_PRELOAD", "0")
    monkeypatch.setenv("ROVERMAP_OVERLAY_KERNEL", "0")
    assert ov.preload(proj) is None
    monkeypatch.delenv("ROVERMAP_OVERLAY_KERNEL")
    assert ov.preload(proj) is None                             # the kernel still, no masks
    assert plan_mod.warm_kernel_soon().wait(60) and ov.store.loads == 0
    monkeypatch.delenv("ROVERMAP_OVERLAY_PRELOAD")
    build_masks(tmp_path / "tiles" / "mosaic-0")              # a masks file to preload
    t = ov.preload(proj)
    assert t is not None
    t.join(30)
    assert ov.store.loads == len(proj.mosaics()) and ov.store.builds == 0
    proj.close()
