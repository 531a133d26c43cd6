"""Frame times while dragging a traverse location in the browser (paper III.B: "even when
applied to data at this scale, the responsiveness of the interface did not suffer").

On a ``rovermap demo --long`` site (50,000+ traverse points, no corrections: the drag re-bends
the whole path, the worst case) headless Chromium drags the middle Navcam location around a
circle for a few seconds while the page records ``requestAnimationFrame`` deltas.  Printed:
mean, p95 and max frame time, frames per second, the fabric re-bend time per frame, and the
same figures for the idle page (the reference: the browser's own frame pacing) as ratios.
Target: at least 60 frames per second.

    .venv/bin/python benchmarks/drag_fps.py [--data benchmarks/out/long] [--seconds 4]

The site is built on first use (``rovermap demo --long --no-navcam --no-serve``, minutes).
The drag is dropped and then undone, so the site is left as it was.  On a ``--dense`` site
(``--data DIR`` of ``rovermap demo --dense``) the middle location is in the dense campaign and
the mosaics of the 300+ locations around it move with the drag (issue 5).
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import math
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
# more trace categories (e.g. 'disabled-by-default-skia' to see canvas raster calls)
EXTRA_CATEGORIES: list[str] = []
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]

RECORDER = """() => {
  window.__frames = [];
  window.__rec = true;
  const loop = (t) => { if (window.__rec) { window.__frames.push(t);
    requestAnimationFrame(loop); } };
  requestAnimationFrame(loop);
  // time each call of obj[name] into window[out] (wrapped once per page)
  const timed = (obj, name, out) => {
    window[out] = [];
    const flag = `__timed_${name}`;
    if (obj[flag]) return;
    const orig = obj[name].bind(obj);
    obj[name] = (...args) => { const t0 = performance.now(); const r = orig(...args);
      window[out].push(performance.now() - t0); return r; };
    obj[flag] = true;
  };
  const rm = window.rovermap;
  timed(rm.rebender, 'moveTo', '__bend');      // the fabric re-bends
  timed(rm.traverse, 'refresh', '__refresh');  // redraw bookkeeping within the re-bend
  timed(rm.map, 'renderFrame_', '__render');   // OpenLayers' frame rendering (all layers)
  // basemap frames kept (canvas untouched) and drawn, web/src/still.js
  window.__still = [rm.basemaps.kept, rm.basemaps.drawn];
}"""
STOP = ("() => { window.__rec = false; const bm = window.rovermap.basemaps; "
        "return [window.__frames, window.__bend, window.__render, window.__refresh, "
        "[bm.kept - window.__still[0], bm.drawn - window.__still[1]]]; }")


def rovermap() -> list[str]:
    exe = Path(sys.executable).with_name("rovermap")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "rovermap.cli"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def served_page(data: Path, workers: int | None = None) -> Iterator[tuple[Any, Any]]:
    """``rovermap serve`` of ``data`` on a free port and a headless Chromium page (1280 x 800)
    on its map, ready; yields ``(browser, page)``, then stops both."""
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    extra = [] if workers is None else ["--workers", str(workers)]
    server = subprocess.Popen([*rovermap(), "--data", str(data), "serve", "--port", str(port),
                               *extra], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(300):
            try:
                urllib.request.urlopen(base + "/api/site", timeout=2).read()
                break
            except OSError:
                time.sleep(0.1)
        from playwright.sync_api import sync_playwright

        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
            try:
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                page.goto(base + "/")
                page.wait_for_selector("body[data-ready=true]", timeout=60000)
                yield browser, page
            finally:
                browser.close()
    finally:
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()


def stats(frames: list[float]) -> dict[str, float]:
    d = sorted(b - a for a, b in itertools.pairwise(frames))
    if not d:
        return {"n": 0, "mean": math.nan, "p95": math.nan, "max": math.nan, "fps": math.nan}
    mean = sum(d) / len(d)
    return {"n": len(d), "mean": mean, "p95": d[min(len(d) - 1, int(0.95 * len(d)))],
            "max": d[-1], "fps": 1000.0 / mean}


def print_trace_summary(path: Path, top: int = 12) -> None:
    """The trace events that took the most time in total (open the file in Perfetto)."""
    ev = json.loads(path.read_text())
    ev = ev["traceEvents"] if isinstance(ev, dict) else ev
    total: dict[str, float] = {}
    count: dict[str, int] = {}
    for e in ev:
        if e.get("ph") == "X" and "dur" in e:
            total[e["name"]] = total.get(e["name"], 0.0) + e["dur"] / 1000
            count[e["name"]] = count.get(e["name"], 0) + 1
    print(f"trace {path}: top events by total time (all threads)")
    for name, t in sorted(total.items(), key=lambda kv: -kv[1])[:top]:
        print(f"  {t:9.1f} ms {count[name]:6d} x  {name}")
    # The renderer main thread's own CPU time (thread time, "tdur": what other processes on
    # a loaded machine do not inflate) per frame, by phase.
    frames = [e for e in ev if e.get("ph") == "X" and e["name"] == "ProxyMain::BeginMainFrame"]
    if frames:
        main = (frames[0]["pid"], frames[0]["tid"])
        phases = {"BeginMainFrame (all)": "ProxyMain::BeginMainFrame",
                  "  rAF callbacks (re-bend + OpenLayers)": "FireAnimationFrame",
                  "  canvas raster + upload (DoUpdateLayers)": "LayerTreeHost::DoUpdateLayers",
                  "  paint": "Paint",
                  "input events": "EventDispatch"}
        print(f"renderer main thread CPU per frame ({len(frames)} frames; thread time):")
        for label, name in phases.items():
            t = sum(e.get("tdur", e["dur"]) for e in ev if e.get("ph") == "X"
                    and e["name"] == name and (e["pid"], e["tid"]) == main) / 1000
            print(f"  {label:<44} {t / len(frames):6.2f} ms")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=REPO / "benchmarks" / "out" / "long")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--percent", type=float, default=100.0, help="zoom during the drag")
    ap.add_argument("--driver", choices=("page", "playwright"), default="page",
                    help="page: one pointermove per animation frame dispatched inside the page "
                         "(a mouse on a 60 Hz display); playwright: page.mouse.move over CDP "
                         "(each move a round trip, so it also measures the test harness)")
    ap.add_argument("--trace", type=Path, default=None,
                    help="write a Chromium trace of the drag here and print where time went")
    ap.add_argument("--before", default="",
                    help="JavaScript run in the page before the drag (experiments, e.g. "
                         "\"rovermap.traverse.lineLayer.setVisible(false)\")")
    a = ap.parse_args()
    if not (a.data / "rovermap.sqlite").exists():
        print(f"building the --long demo site in {a.data} (a few minutes) ...", flush=True)
        subprocess.run([*rovermap(), "--data", str(a.data), "demo", "--long", "--no-navcam",
                        "--no-serve"], check=True)
    with served_page(a.data, workers=1) as (browser, page):
        info = page.evaluate("""(pct) => {
          const rm = window.rovermap, d = rm.traverse.data;
          const idx = d.diamonds[d.diamonds.length >> 1];
          rm.view.setCenter(rm.traverse.position(idx));
          rm.view.setResolution(rm.fullResolution * 100 / pct);
          rm.select(idx);
          return {n: d.n, idx, anchors: d.anchors.size, version: rm.sync.version};
        }""", a.percent)
        page.wait_for_function("() => !window.rovermap.loading.busy", timeout=60000)
        if a.before:
            page.evaluate(f"() => {{ {a.before}; }}")
        page.wait_for_timeout(500)
        box = page.locator("#map").bounding_box()
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        # reference: the idle page
        page.evaluate(RECORDER)
        page.wait_for_timeout(int(a.seconds * 1000))
        idle_frames, *_ = page.evaluate(STOP)
        # the drag: round and round a 60 px circle
        page.mouse.move(cx, cy)
        page.mouse.down()
        page.mouse.move(cx + 2, cy)
        if a.trace:
            browser.start_tracing(page=page, path=str(a.trace),
                                  categories=['devtools.timeline', 'blink', 'cc', 'viz',
                                              'toplevel', *EXTRA_CATEGORIES])
        page.evaluate(RECORDER)
        t0 = time.monotonic()
        moves = 0
        if a.driver == "page":
            # The same circle, one pointermove per frame, dispatched where OpenLayers
            # listens during a drag (the document), as a real mouse would deliver them.
            moves = page.evaluate("""([cx, cy, ms]) => new Promise((done) => {
              let k = 0; const t0 = performance.now();
              const step = () => {
                const ang = k * 0.15; k++;
                const ev = new PointerEvent('pointermove', {bubbles: true, cancelable: true,
                  pointerId: 1, pointerType: 'mouse', isPrimary: true, buttons: 1,
                  clientX: cx + 60 * Math.sin(ang), clientY: cy - 60 + 60 * Math.cos(ang)});
                document.elementFromPoint(cx, cy).dispatchEvent(ev);
                if (performance.now() - t0 < ms) requestAnimationFrame(step); else done(k);
              };
              requestAnimationFrame(step);
            })""", [cx, cy, a.seconds * 1000])
        else:
            while time.monotonic() - t0 < a.seconds:
                ang = moves * 0.15
                page.mouse.move(cx + 60 * math.sin(ang), cy - 60 + 60 * math.cos(ang))
                moves += 1
        drag_frames, bends, renders, refreshes, still = page.evaluate(STOP)
        if a.trace:
            browser.stop_tracing()
        page.mouse.up()
        page.wait_for_function(f"() => window.rovermap.sync.version > {info['version']}",
                               timeout=30000)
        page.evaluate("() => window.rovermap.sync.edit('undo', "
                      "(b) => window.rovermap.api.undo(b))")
    idle, drag = stats(idle_frames), stats(drag_frames)
    bend_mean = sum(bends) / len(bends) if bends else math.nan
    bend_max = max(bends) if bends else math.nan
    print(f"driver: {a.driver}")
    print(f"site: {info['n']} traverse points, dragging location {info['idx']} "
          f"({info['anchors']} corrected locations: the whole path re-bends), "
          f"zoom {a.percent:g} %, {a.seconds:g} s, {moves} pointer moves, "
          f"{len(bends)} re-bends")
    print(f"{'':8} {'frames':>7} {'mean ms':>8} {'p95 ms':>8} {'max ms':>8} {'fps':>7}")
    for name, s in (("idle", idle), ("drag", drag)):
        print(f"{name:8} {s['n']:7d} {s['mean']:8.2f} {s['p95']:8.2f} {s['max']:8.2f} "
              f"{s['fps']:7.1f}")
    print(f"re-bend (fabric.restretchAround + refresh): mean {bend_mean:.2f} ms, "
          f"max {bend_max:.2f} ms per frame")
    if refreshes:
        print(f"  of which TraverseView.refresh (redraw request, listeners): mean "
              f"{sum(refreshes) / len(refreshes):.2f} ms")
    print(f"basemap canvas during the drag: kept {still[0]} frames, redrawn {still[1]} "
          f"(web/src/still.js)")
    if renders:
        rs = sorted(renders)
        print(f"OpenLayers frame render during the drag: mean {sum(rs) / len(rs):.2f} ms, "
              f"p95 {rs[int(0.95 * (len(rs) - 1))]:.2f} ms, max {rs[-1]:.2f} ms "
              f"({len(rs)} renders)")
    print(f"ratios drag/idle: mean {drag['mean'] / idle['mean']:.2f}, "
          f"p95 {drag['p95'] / idle['p95']:.2f}, fps {drag['fps'] / idle['fps']:.2f}")
    if a.trace:
        print_trace_summary(a.trace)
    ok = drag["fps"] >= 59.0
    print(json.dumps({"idle": idle, "drag": drag, "bend_mean_ms": bend_mean,
                      "target_fps": 60, "meets_target": ok}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
