"""Frame rate while panning and zooming over the dense Navcam area (paper III.C: the map stays
as responsive over hundreds of mosaics as over one).

On a ``rovermap demo --dense`` site headless Chromium pans the map round a circle (DragPan,
one pointer move per animation frame, as a mouse on a 60 Hz display) and then zooms in and
out with the wheel, first centred on the dense campaign (300+ overlapping mosaics, the
heaviest view of the site) and then on a lone Navcam location elsewhere on the traverse (the
reference: one mosaic), in the same run.  Printed per place and phase: frames, mean / p95 /
max frame time, frames per second, frames over 50 ms, and the mosaic tiles and overlay plans
the page fetched; then the dense / lone ratios.  Target: the dense area as smooth as the lone
mosaic (fps ratio near 1) and at the display's 60 fps.

    .venv/bin/python benchmarks/pan_fps.py --data DATA [--percent 100] [--seconds 4]

DATA must be a built demo site with its mosaics (``rovermap --data DATA demo --dense
--no-serve``: about an hour on 2 cores, most of it synthesising the 395 Navcam clouds).
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from drag_fps import print_trace_summary, served_page, stats

FRAMES = """() => {
  window.__frames = []; window.__rec = true;
  const loop = (t) => { if (window.__rec) { window.__frames.push(t);
    requestAnimationFrame(loop); } };
  requestAnimationFrame(loop);
  window.__stats0 = window.rovermap.mosaics ? window.rovermap.mosaics.stats() : null;
}"""
STOP = """() => { window.__rec = false; const s = window.rovermap.mosaics ?
  window.rovermap.mosaics.stats() : null;
  return [window.__frames, window.__stats0, s]; }"""

PAN = """([cx, cy, ms]) => new Promise((done) => {
  const target = document.elementFromPoint(cx, cy);
  const ev = (type, x, y, buttons) => new PointerEvent(type, {bubbles: true, cancelable: true,
    pointerId: 1, pointerType: 'mouse', isPrimary: true, button: 0, buttons, clientX: x,
    clientY: y});
  target.dispatchEvent(ev('pointerdown', cx, cy, 1));
  let k = 0; const t0 = performance.now();
  const step = () => {
    const a = k * 0.05; k++;
    const x = cx + 150 * Math.sin(a), y = cy - 150 + 150 * Math.cos(a);
    document.dispatchEvent(ev('pointermove', x, y, 1));
    if (performance.now() - t0 < ms) { requestAnimationFrame(step); }
    else { document.dispatchEvent(ev('pointerup', x, y, 0)); done(k); }
  };
  requestAnimationFrame(step);
})"""

ZOOM = """([cx, cy, ms]) => new Promise((done) => {
  const target = document.elementFromPoint(cx, cy);
  let k = 0; const t0 = performance.now();
  const step = () => {
    // two notches in, two out: a scroll wheel rolled back and forth about the centre
    const dy = (k % 4 < 2) ? -100 : 100; k++;
    target.dispatchEvent(new WheelEvent('wheel', {bubbles: true, cancelable: true,
      clientX: cx, clientY: cy, deltaY: dy, deltaMode: 0}));
    if (performance.now() - t0 < ms) { setTimeout(step, 300); } else { done(k); }
  };
  step();
})"""


LONE = """(points) => { const rm = window.rovermap; let best = points[0], far = -1;
  for (const i of points) { const [x, y] = rm.traverse.position(i); let near = Infinity;
    for (const j of points) { if (j !== i) { const [u, v] = rm.traverse.position(j);
      near = Math.min(near, Math.hypot(u - x, v - y)); } }
    if (near > far) { far = near; best = i; } }
  return [best, far]; }"""


def run_place(page, name: str, centre: list[float], percent: float, seconds: float,
              box: dict, trace=None) -> dict:
    page.evaluate("""([c, pct]) => { const rm = window.rovermap;
      rm.view.setCenter(c); rm.view.setResolution(rm.fullResolution * 100 / pct); }""",
                  [centre, percent])
    page.wait_for_function("() => !window.rovermap.loading.busy", timeout=120000)
    page.wait_for_timeout(500)
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    out = {}
    for phase, script in (("pan", PAN), ("zoom", ZOOM)):
        if trace and phase == trace[2]:
            trace[0].start_tracing(page=page, path=str(trace[1]), categories=[
                "devtools.timeline", "blink", "cc", "viz", "toplevel"])
        page.evaluate(FRAMES)
        page.evaluate(script, [cx, cy, seconds * 1000])
        frames, s0, s1 = page.evaluate(STOP)
        if trace and phase == trace[2]:
            trace[0].stop_tracing()
        st = stats(frames)
        d = sorted(b - a for a, b in itertools.pairwise(frames))
        st["over50"] = sum(1 for x in d if x > 50)
        st["tiles"] = (s1["tiles"] - s0["tiles"]) if s0 and s1 else 0
        st["plans"] = (s1["plans"] - s0["plans"]) if s0 and s1 else 0
        out[phase] = st
        page.evaluate("""([c, pct]) => { const rm = window.rovermap;
          rm.view.setCenter(c); rm.view.setResolution(rm.fullResolution * 100 / pct); }""",
                      [centre, percent])
        page.wait_for_function("() => !window.rovermap.loading.busy", timeout=120000)
    out["name"] = name
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--trace", type=Path, default=None,
                    help="write a Chromium trace of the dense area's pan here and summarise it")
    ap.add_argument("--trace-phase", choices=("pan", "zoom"), default="pan",
                    help="the phase --trace records")
    ap.add_argument("--percent", type=float, default=100.0,
                    help="zoom while panning (mosaics show from 50 %%)")
    a = ap.parse_args()
    plan_file = a.data / "demo" / "navcam_plan.json"
    if not plan_file.exists():
        print(f"{a.data}: not a demo site with Navcam mosaics ({plan_file} missing)",
              file=sys.stderr)
        return 2
    plan = json.loads(plan_file.read_text())
    with served_page(a.data) as (browser, page):
        box = page.locator("#map").bounding_box()
        places = []
        dense = [e["point"] for e in plan["locations"] if e.get("dense")]
        if dense:
            # the median of the campaign's locations: the most mosaics in one view (the box's
            # centre is on the crater's rim, half of it inside the keep-out)
            xy = page.evaluate("(ps) => ps.map((p) => window.rovermap.traverse.position(p))",
                               dense)
            places.append(("dense", [statistics.median(v[0] for v in xy),
                                     statistics.median(v[1] for v in xy)]))
        # the Navcam location farthest from any other: one mosaic in view
        lone, gap = page.evaluate(LONE, [e["point"] for e in plan["locations"]])
        places.append(("lone", page.evaluate(
            "(i) => window.rovermap.traverse.position(i)", lone)))
        n_mosaics = page.evaluate(
            "() => window.rovermap.mosaics ? window.rovermap.mosaics.byPoint.size : 0")
        results = [run_place(page, name, c, a.percent, a.seconds, box,
                             (browser, a.trace, a.trace_phase) if a.trace and k == 0 else None)
                   for k, (name, c) in enumerate(places)]
    print(f"site {a.data}: {n_mosaics} mosaics; zoom {a.percent:g} %, {a.seconds:g} s a phase; "
          f"lone location {lone} ({gap:.0f} m from the next)")
    print(f"{'place':6} {'phase':5} {'frames':>6} {'mean ms':>8} {'p95 ms':>7} {'max ms':>7} "
          f"{'fps':>6} {'>50ms':>6} {'tiles':>6} {'plans':>6}")
    for r in results:
        for phase in ("pan", "zoom"):
            s = r[phase]
            print(f"{r['name']:6} {phase:5} {s['n']:6d} {s['mean']:8.2f} {s['p95']:7.2f} "
                  f"{s['max']:7.2f} {s['fps']:6.1f} {s['over50']:6d} {s['tiles']:6d} "
                  f"{s['plans']:6d}")
    if len(results) == 2:
        d, lone_r = results
        for phase in ("pan", "zoom"):
            print(f"ratio dense / lone, {phase}: fps {d[phase]['fps'] / lone_r[phase]['fps']:.2f}"
                  f", p95 {d[phase]['p95'] / lone_r[phase]['p95']:.2f}")
    if a.trace:
        print_trace_summary(a.trace)
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
