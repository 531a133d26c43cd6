"""The wheel is the product: the map served by an installed ``rovermap``, in Chromium.

Runs only when named (``make wheeltest``, CI): it builds nothing itself.  ``make wheeltest``
builds the wheel (``python -m build``), installs it in a fresh venv outside the clone and
points ``ROVERMAP_INSTALLED`` at that venv's ``rovermap`` executable.  The test then builds a
small demo site and serves it with that executable (working folder outside the clone, no
PYTHONPATH), and checks that the page, its bundle and its tiles come from the installed
package and that the map draws.
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from tests.conftest import free_port

pytestmark = pytest.mark.installed

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = "/usr/bin/chromium"


@pytest.fixture(scope="module")
def exe() -> Path:
    value = os.environ.get("ROVERMAP_INSTALLED")
    if not value:
        pytest.fail("ROVERMAP_INSTALLED is not set: run `make wheeltest` (it builds the wheel, "
                    "installs it in a fresh venv and sets ROVERMAP_INSTALLED to its rovermap)")
    p = Path(value)
    assert p.is_file(), f"ROVERMAP_INSTALLED={p} is not a file"
    return p


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "ROVERMAP_STATIC_DIR", "ROVERMAP_WEB_DIR", "VIRTUAL_ENV")}
    return env


@pytest.fixture(scope="module")
def installed_static(exe: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The front-end folder inside the installed package (not in this clone)."""
    cwd = tmp_path_factory.mktemp("cwd")
    r = subprocess.run([str(exe.with_name("python")), "-c",
                        "import rovermap.server.frontend as f; print(f.package_static())"],
                       cwd=cwd, env=_env(), capture_output=True, text=True, check=True)
    static = Path(r.stdout.strip())
    assert REPO not in static.parents, f"{static} is inside the clone {REPO}"
    assert (static / "index.html").is_file(), f"the wheel has no front end: {static}"
    return static


@pytest.fixture(scope="module")
def served(exe: Path, installed_static: Path,
           tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    """The installed ``rovermap`` serving a 1024 px demo site; yields (base URL, log)."""
    cwd = tmp_path_factory.mktemp("site")
    data = cwd / "data"
    r = subprocess.run([str(exe), "--data", str(data), "demo", "--size", "1024", "--no-navcam",
                        "--no-serve"], cwd=cwd, env=_env(), capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    port = free_port()
    log = cwd / "server.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([str(exe), "--data", str(data), "serve", "--port", str(port),
                                 "--workers", "1"], cwd=cwd, env=_env(), stdout=out,
                                stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while True:
            assert proc.poll() is None, log.read_text()
            try:
                if httpx.get(f"{url}/api/site", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert time.monotonic() < deadline, f"no server within 30 s:\n{log.read_text()}"
            time.sleep(0.1)
        yield url, log
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_page_and_bundle_come_from_the_installed_package(
        served: tuple[str, Path], installed_static: Path) -> None:
    url, log = served
    assert "front end" not in log.read_text(), log.read_text()
    page = httpx.get(url + "/")
    assert page.status_code == 200
    assert page.text == (installed_static / "index.html").read_text()
    for name in (installed_static / "assets").iterdir():
        if name.suffix in (".js", ".css"):
            got = httpx.get(f"{url}/assets/{name.name}", headers={"Accept-Encoding": "identity"})
            assert got.status_code == 200 and got.content == name.read_bytes(), name
            assert "immutable" in got.headers["cache-control"]
    # the unbundled sources and node_modules of a checkout are never served
    for path in ("/src/main.js", "/vendor/ol/ol.css"):
        assert httpx.get(url + path).status_code == 404, path


def test_the_installed_map_draws_its_basemap(served: tuple[str, Path]) -> None:
    from playwright.sync_api import sync_playwright

    url, _ = served
    assert Path(CHROMIUM).exists(), f"{CHROMIUM} is not installed (apt-get install chromium)"
    errors: list[str] = []
    requests: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                    args=["--no-sandbox", "--disable-gpu"])
        try:
            page = browser.new_page(viewport={"width": 1024, "height": 700})
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("requestfinished", lambda r: requests.append(r.url))
            page.goto(url + "/")
            page.wait_for_selector("body[data-ready=true]", timeout=30000)
            page.wait_for_function("() => !window.rovermap.loading.busy", timeout=30000)
            layers = page.evaluate("() => window.rovermap.byId.size")
            tiles = [u for u in requests if "/tiles/" in u]
        finally:
            browser.close()
    assert not errors, errors
    assert layers >= 1
    assert tiles, f"no tile was fetched: {requests}"
    local = [u.removeprefix(url) for u in requests]
    assert all(u == "/" or u.startswith(("/assets/", "/api/", "/tiles/")) for u in local), local
