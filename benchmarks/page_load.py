"""First page load: the bundled front end (esbuild, as served now) vs the unbundled ES modules.

The reference is the page as it was served before bundling: ``web/index.html`` with an import
map, ``/src/*.js`` one module per file and OpenLayers from ``/vendor/`` (``web/node_modules``),
no compression.  Both variants run in the same run over the same project and the same API and
tiles (the unbundled one is the rovermap app with those two folders mounted in front of it).
Each load is a fresh browser context (cold HTTP cache) in headless Chromium at 1280 x 800.

Printed per variant (median of ``--runs`` loads): requests, bytes transferred (sum of the
Resource Timing ``transferSize``, headers included), time to the first tile's response
(``responseEnd`` of the first ``/tiles/`` entry), time to the page's ``data-ready`` and time
until the first view's tiles have all loaded; then bundled / unbundled ratios.
``--cpu-throttle 4`` slows the page's CPU four-fold (a loaded machine).

    .venv/bin/python benchmarks/page_load.py [--data DIR] [--runs 5] [--cpu-throttle 1]

DATA defaults to benchmarks/out/page_load (a ``rovermap demo --size 2048 --no-navcam`` site,
built when missing).
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
WEB = REPO / "web"
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking"]

UNBUNDLED_HEAD = """<link rel="stylesheet" href="/vendor/ol/ol.css">
<script type="importmap">
{"imports": {"ol/": "/vendor/ol/", "rbush": "/vendor/rbush/index.js",
             "quickselect": "/vendor/quickselect/index.js"}}
</script>"""

MEASURE = """() => {
  const res = performance.getEntriesByType('resource');
  const nav = performance.getEntriesByType('navigation')[0];
  const tiles = res.filter((e) => e.name.includes('/tiles/')).map((e) => e.responseEnd);
  return {requests: res.length + 1,
          bytes: res.reduce((s, e) => s + e.transferSize, nav.transferSize),
          first_tile: tiles.length ? Math.min(...tiles) : NaN,
          tiles: tiles.length};
}"""


def unbundled_app(data: Path) -> Any:
    """The rovermap app with the pre-bundling front end (import map, /src, /vendor) in front."""
    from starlette.applications import Starlette
    from starlette.responses import HTMLResponse
    from starlette.routing import Mount, Route
    from starlette.staticfiles import StaticFiles

    from rovermap.server.app import create_app
    from rovermap.server.settings import Settings

    html = (WEB / "index.html").read_text()
    html = html.replace("<!-- rovermap:css -->", UNBUNDLED_HEAD)
    html = html.replace("<!-- rovermap:js -->", '<script type="module" src="/src/main.js">'
                        "</script>")
    front = Starlette(routes=[
        Route("/", lambda request: HTMLResponse(html, headers={"Cache-Control": "no-cache"})),
        Mount("/src", StaticFiles(directory=WEB / "src")),
        Mount("/vendor", StaticFiles(directory=WEB / "node_modules")),
    ])
    api = create_app(Settings.from_env(data))

    async def app(scope: dict[str, Any], receive: Any, send: Any) -> None:
        path = scope.get("path", "")
        if scope["type"] == "http" and (path == "/" or path.startswith(("/src/", "/vendor/"))):
            await front(scope, receive, send)
        else:
            await api(scope, receive, send)

    return app


def serve(variant: str, data: Path, port: int) -> None:
    import uvicorn

    if variant == "unbundled":
        app = unbundled_app(data)
    else:
        from rovermap.server.app import create_app
        from rovermap.server.settings import Settings

        app = create_app(Settings.from_env(data))
    uvicorn.run(app, host="127.0.0.1", port=port, log_level="warning", access_log=False)


@contextlib.contextmanager
def server(variant: str, data: Path) -> Iterator[str]:
    sys.path.insert(0, str(REPO))
    from tests.conftest import free_port

    port = free_port()
    proc = subprocess.Popen([sys.executable, __file__, "--serve", variant, str(data), str(port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(300):
            try:
                urllib.request.urlopen(base + "/api/site", timeout=2).read()
                break
            except OSError:
                time.sleep(0.1)
        yield base
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


def load_once(browser: Any, base: str, throttle: float) -> dict[str, float]:
    ctx = browser.new_context(viewport={"width": 1280, "height": 800})
    try:
        page = ctx.new_page()
        if throttle > 1:
            cdp = ctx.new_cdp_session(page)
            cdp.send("Emulation.setCPUThrottlingRate", {"rate": throttle})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        t0 = time.perf_counter()
        page.goto(base + "/")
        page.wait_for_selector("body[data-ready=true]", timeout=120000)
        ready = page.evaluate("() => performance.now()")
        page.wait_for_function("() => !window.rovermap.loading.busy", timeout=120000)
        done = page.evaluate("() => performance.now()")
        wall = time.perf_counter() - t0
        m = page.evaluate(MEASURE)
        if errors:
            raise RuntimeError(f"page errors: {errors}")
        return {**m, "ready": ready, "view_loaded": done, "wall": wall * 1000}
    finally:
        ctx.close()


def measure(variant: str, data: Path, runs: int, throttle: float) -> dict[str, float]:
    from playwright.sync_api import sync_playwright

    with server(variant, data) as base, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        try:
            load_once(browser, base, throttle)  # warm the server (disk cache, imports)
            rows = [load_once(browser, base, throttle) for _ in range(runs)]
        finally:
            browser.close()
    return {k: statistics.median(r[k] for r in rows) for k in rows[0]}


def ensure_site(data: Path) -> None:
    if (data / "tiles").is_dir():
        return
    subprocess.run([sys.executable, "-m", "rovermap", "--data", str(data), "demo", "--size",
                    "2048", "--no-navcam", "--no-serve"], check=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=HERE / "out" / "page_load")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--cpu-throttle", type=float, default=1.0)
    ap.add_argument("--quick", action="store_true", help="3 runs")
    ap.add_argument("--serve", nargs=3, metavar=("VARIANT", "DATA", "PORT"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.serve:
        serve(a.serve[0], Path(a.serve[1]), int(a.serve[2]))
        return
    runs = 3 if a.quick else a.runs
    ensure_site(a.data)
    res = {v: measure(v, a.data, runs, a.cpu_throttle) for v in ("unbundled", "bundled")}
    print(f"first page load, median of {runs} cold loads, CPU throttle x{a.cpu_throttle:g}")
    print(f"{'':<10} {'requests':>8} {'KiB':>8} {'1st tile ms':>11} {'ready ms':>9} "
          f"{'view ms':>8}")
    for v, r in res.items():
        print(f"{v:<10} {r['requests']:>8.0f} {r['bytes'] / 1024:>8.0f} {r['first_tile']:>11.0f} "
              f"{r['ready']:>9.0f} {r['view_loaded']:>8.0f}")
    b, u = res["bundled"], res["unbundled"]
    print(f"bundled / unbundled: requests {b['requests'] / u['requests']:.2f}, bytes "
          f"{b['bytes'] / u['bytes']:.2f}, first tile {b['first_tile'] / u['first_tile']:.2f}, "
          f"ready {b['ready'] / u['ready']:.2f}, view {b['view_loaded'] / u['view_loaded']:.2f}")


if __name__ == "__main__":
    main()
