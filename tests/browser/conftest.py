"""Browser tests: the real server (`rovermap serve`) on a small project, driven through
Debian's Chromium with Python Playwright.

The project comes from ``rovermap demo --size 1024 --no-navcam --no-serve`` plus three small
synthetic Navcam mosaics (:mod:`fixture_project`).
Screenshots go to ``tests/browser/screenshots/`` (git-ignored).
"""

from __future__ import annotations

import contextlib
import importlib.util
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from tests.conftest import running_server

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
SCREENSHOTS = HERE / "screenshots"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
VIEWPORT = {"width": 1280, "height": 800}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Every test in this folder drives Chromium: mark it ``browser`` (so ``-m "not browser"``,
    `make test-fast`, excludes it) whether or not its module says so."""
    for item in items:
        if item.path.is_relative_to(HERE):
            item.add_marker(pytest.mark.browser)


def _rovermap() -> list[str]:
    exe = Path(sys.executable).with_name("rovermap")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "rovermap.cli"]


def _load_fixture_builder() -> Any:
    spec = importlib.util.spec_from_file_location("rovermap_browser_mosaics",
                                                  HERE / "fixture_project.py")
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def project_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The demo site at 1024 px (256 m square) plus three small synthetic Navcam mosaics."""
    root = tmp_path_factory.mktemp("browser") / "data"
    # --no-navcam: the demo's mosaics take minutes to build and the suite has ~3 minutes
    r = subprocess.run([*_rovermap(), "--data", str(root), "demo", "--size", "1024",
                        "--no-navcam", "--no-serve"], timeout=300, capture_output=True,
                       text=True)
    if r.returncode != 0:
        raise RuntimeError(f"rovermap demo failed:\n{r.stderr[-3000:]}")
    from rovermap.project import Project

    proj = Project(root, create=False)
    has_mosaics = bool(proj.mosaics())
    proj.close()
    if not has_mosaics:
        _load_fixture_builder().add_mosaics(root)
    return root


@pytest.fixture(scope="session")
def server(project_dir: Path) -> Iterator[str]:
    """`rovermap serve` in a subprocess; yields its base URL."""
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is not installed: `make test` installs it (apt-get install "
                    "chromium); the browser tests are never skipped")
    with running_server(project_dir, env={"ROVERMAP_WEB_DIR": str(REPO / "web")}) as base:
        yield base


@pytest.fixture(scope="session")
def browser(server: str) -> Iterator[Any]:
    """Chromium; depends on the server so that it closes first (no open event streams)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


class MapPage:
    """A loaded map page with helpers over ``window.rovermap``."""

    def __init__(self, page: Any, base: str) -> None:
        self.page = page
        self.base = base
        self.errors: list[str] = []
        page.on("pageerror", lambda e: self.errors.append(str(e)))

    def open(self) -> MapPage:
        self.page.goto(self.base + "/")
        self.page.wait_for_selector("body[data-ready=true]", timeout=15000)
        self.settle()
        return self

    def js(self, expr: str, arg: Any = None) -> Any:
        """Evaluate ``expr`` (a function of ``(rm, arg)``) on ``window.rovermap``."""
        return self.page.evaluate(f"([arg]) => {{ const rm = window.rovermap; return ({expr}); }}",
                                  [arg])

    def settle(self, ms: int = 0) -> None:
        """Wait for animations, loads and the next rendered frames."""
        self.page.wait_for_function(
            "() => !window.rovermap.view.getAnimating() && !window.rovermap.loading.busy")
        self.page.evaluate("() => { window.rovermap.map.renderSync(); return new Promise(r => "
                           "requestAnimationFrame(() => requestAnimationFrame(r))); }")
        if ms:
            self.page.wait_for_timeout(ms)

    def frames(self, n: int = 2) -> None:
        """Wait until the page has drawn ``n`` more animation frames (after input events,
        which Playwright has already dispatched, so their handlers have run)."""
        self.page.evaluate("n => new Promise(r => { const f = k => k ? requestAnimationFrame("
                           "() => f(k - 1)) : r(true); f(n); })", n)

    def click_map(self, px: float, py: float) -> None:
        """Click page pixel (px, py) and wait for the map's ``singleclick`` (OpenLayers sends
        it once no second click came within its double-click delay) to be handled."""
        self.page.evaluate("() => { window.__rmClicks = 0; window.rovermap.map.once("
                           "'singleclick', () => { setTimeout(() => window.__rmClicks++); }); }")
        self.page.mouse.click(px, py)
        self.page.wait_for_function("() => window.__rmClicks > 0")

    def patched(self, path: str) -> Any:
        """``with mp.patched('/api/layers/')``: wait for the PATCH of ``path`` the block sends
        (the layer panel saves visibility, opacity and order)."""
        return self.page.expect_response(
            lambda r: r.request.method == "PATCH" and path in r.url and r.ok)

    def set_view(self, center: list[float], percent: float) -> None:
        self.js("(rm.view.setCenter(arg[0]), rm.view.setResolution(rm.fullResolution * 100 / "
                "arg[1]), true)", [center, percent])
        self.settle()

    def map_box(self) -> dict[str, float]:
        return self.page.locator("#map").bounding_box()

    def select(self, idx: int, percent: float = 400) -> list[float]:
        """Centre location ``idx`` at ``percent`` zoom and click its diamond; waits for its
        details; returns its position."""
        pos = self.js("rm.traverse.position(arg)", idx)
        self.set_view(pos, percent)
        px, py = self.pixel_of(*pos)
        self.page.mouse.click(px, py)
        self.page.wait_for_selector(f"#details[data-idx='{idx}']")
        return pos

    def press_and_drag(self, px: float, py: float, steps: int, dx: float = 4,
                       dy: float = 3) -> None:
        """Press the left button at page pixel (px, py) and move by (dx, dy) ``steps`` times
        (still pressed)."""
        self.page.mouse.move(px, py)
        self.page.mouse.down()
        for k in range(1, steps + 1):
            self.page.mouse.move(px + dx * k, py + dy * k)

    def pixel_of(self, x: float, y: float) -> tuple[float, float]:
        """Page pixel of site coordinate (x, y)."""
        px = self.js("rm.map.getPixelFromCoordinate(arg)", [x, y])
        box = self.map_box()
        return box["x"] + px[0], box["y"] + px[1]

    def coord_at(self, px: float, py: float) -> list[float]:
        """Site coordinate under page pixel (px, py)."""
        box = self.map_box()
        return self.js("rm.map.getCoordinateFromPixel(arg)", [px - box["x"], py - box["y"]])

    def shot(self, name: str) -> Path:
        SCREENSHOTS.mkdir(exist_ok=True)
        p = SCREENSHOTS / f"{name}.png"
        self.page.screenshot(path=str(p))
        return p


@pytest.fixture(scope="session")
def context(browser: Any) -> Iterator[Any]:
    """One browser context for the session (its HTTP cache makes later pages load faster)."""
    ctx = browser.new_context(viewport=VIEWPORT, accept_downloads=True)
    yield ctx
    ctx.close()


@pytest.fixture(scope="session")
def shared_page(context: Any, server: str) -> MapPage:
    """One map page reused by the tests (loading ~200 ES modules takes a few seconds)."""
    return MapPage(context.new_page(), server).open()


@pytest.fixture
def map_page(shared_page: MapPage) -> Iterator[MapPage]:
    """The shared map page, reset: no tool, nothing selected, the whole site in view."""
    mp = shared_page
    mp.errors.clear()
    mp.page.keyboard.press("Escape")
    mp.js("(rm.toolbar.activate(null), rm.select(-1), rm.messages.clear(), "
          "rm.view.cancelAnimations(), rm.view.fit(rm.extent), true)")
    mp.settle()
    yield mp
    errors = list(mp.errors)
    assert not errors, f"page errors: {errors}"


@pytest.fixture
def new_map_page(context: Any, server: str) -> Iterator[Any]:
    """A factory of further pages (shared editing, reload)."""
    pages: list[MapPage] = []

    def make() -> MapPage:
        mp = MapPage(context.new_page(), server).open()
        pages.append(mp)
        return mp

    yield make
    for mp in pages:
        with contextlib.suppress(Exception):
            mp.page.close()
    errors = [e for mp in pages for e in mp.errors]
    assert not errors, f"page errors: {errors}"


@pytest.fixture
def api(server: str) -> Any:
    """Tiny JSON client for checking what the server stored."""
    import httpx

    # Writes need the server's own Origin (the server refuses cross-site writes).
    with httpx.Client(base_url=server, timeout=10, headers={"Origin": server}) as c:
        yield c
