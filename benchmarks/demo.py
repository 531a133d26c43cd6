"""The dense demo's build time per phase, against the 10-minute target and the previous code.

Issue 12 item 5: ``rovermap demo --dense --no-serve`` into a fresh folder in under 600 s on
two cores.  This benchmark

1. (unless ``--quick``) runs exactly that command in a subprocess and prints, per phase (the
   ``timing`` the build records in the project meta ``demo``: basemap, DEM, tile pyramids,
   traverse, Navcam mosaics), the wall seconds, the CPU seconds (the build process, all its
   threads and its worker processes) and the CPU utilisation ``CPU s / wall s`` (2.0 = both
   cores busy), then the whole command's wall and CPU time beside the 600 s target;
2. times the per-location Navcam work on a sample of the dense demo's locations (spread over
   the traverse and the crater-wall campaign, full and partial panoramas), on copies of the
   same site, two ways:

   * **reference**: the previous code path, kept here (:func:`reference_job`,
     :func:`_reference_init`): a two-process pool whose workers run with their default
     threads, synthesise the cloud with terrain grids over whole bounding boxes and the
     row-gather bilinear terrain, write the cloud, read it back, grid it, fill the overhead
     image's gaps level by level from the full-resolution image (:func:`fill_gaps_reference`)
     and write the GeoTIFFs at deflate level 6, then the tile pyramid;
   * **now**: :func:`rovermap.demo.site.build_navcam` on the same points;

   and prints wall, CPU and utilisation per location for both, the ratio, and the dense
   demo's total extrapolated from them (the measured phases before the Navcam step plus
   ``locations x wall per location``).

The machine is shared: the load average is printed beside every figure; CPU seconds are the
steadier measure.

    .venv/bin/python benchmarks/demo.py [--quick] [--sample 12] [--data DIR] [--keep]

``--quick`` skips the full run (1); the site for (2) is then built once without its Navcam
mosaics (about 1.5 min), or taken from ``--base DIR`` (a folder that ``build_demo(...,
dense=True, navcam=False)`` made).  ``--default`` also times the default (not dense) demo.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
# the previous code, kept once: the property tests check the new code equals it bit for bit
from tests.properties.test_fill_gaps_reference import fill_gaps_reference
from tests.properties.test_terrain_reference import fine_reference, smooth_reference

TARGET_S = 600.0
PHASES = ("basemap", "preview", "dem", "pyramid", "traverse", "navcam")


def load() -> str:
    """The 1-minute load average, for the figures beside it."""
    return f"load {os.getloadavg()[0]:.1f}"


def children_cpu() -> float:
    """CPU seconds of this process's finished children (and theirs)."""
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ch.ru_utime + ch.ru_stime


def _every_cell(cx: npt.NDArray[np.float64], cy: npt.NDArray[np.float64], *args: Any,
                **kw: Any) -> npt.NDArray[np.bool_]:
    """The previous terrain grids: every cell of each ring's bounding box evaluated."""
    return np.ones((cy.size, cx.size), dtype=bool)


def _reference_init() -> None:
    """A reference worker: the previous code (default threads; terrain grids over the whole
    bounding boxes; row-gather bilinear terrain; level-by-level gap filling; deflate 6)."""
    from rovermap.demo.terrain import Terrain
    from rovermap.navcam import products, synth

    vars(products).update(ZLEVEL=6, fill_gaps=fill_gaps_reference)  # zlib's default level
    vars(synth).update(ring_cells=_every_cell)
    Terrain._fine = fine_reference  # type: ignore[method-assign]
    Terrain._smooth_channels = smooth_reference  # type: ignore[method-assign]


def reference_job(job: dict[str, Any]) -> dict[str, Any]:
    """The previous per-location path: synthesise, write the cloud, build from the file."""
    from rovermap.build import atomic_file
    from rovermap.demo.site import _terrain_for
    from rovermap.demo.traverse import rotate_cloud
    from rovermap.navcam.products import build_location
    from rovermap.navcam.synth import synthesize_cloud

    terrain = _terrain_for(job["seed"], job["extent"])
    f = Path(job["file"])
    pts, inten = synthesize_cloud(terrain.height, terrain.albedo, job["true_xy"],
                                  job["heading"], seed=job["cloud_seed"],
                                  size_px=job["size_px"], azimuth_range=job["azimuth"],
                                  sample=terrain.sample)
    pts = rotate_cloud(pts, job.get("heading_error", 0.0))
    with atomic_file(f) as tmp:
        np.savez(tmp, points=pts, intensity=inten)
    return build_location(job["root"], job["point"], [f], site=job["site"],
                          position=job["position"], site_drive=job["site_drive"])


def _jobs(root: Path, points: list[int]) -> list[dict[str, Any]]:
    """The demo's Navcam jobs for ``points`` (as :func:`build_navcam` makes them)."""
    from rovermap.demo.site import demo_dir, truth
    from rovermap.demo.traverse import mosaic_heading_error
    from rovermap.project import Project

    p = Project(root)
    try:
        meta = p.get_meta("demo") or {}
        seed, extent = int(meta["params"]["seed"]), meta["params"]["size"] * 0.25
        tr = truth(root)
        trav = p.traverse()
        assert trav is not None
        site = p.require_site().to_dict()
    finally:
        p.close()
    nav = tr["navcam_idx"]
    (demo_dir(root) / "clouds").mkdir(parents=True, exist_ok=True)
    out = []
    for k in (int(np.flatnonzero(nav == i)[0]) for i in points):
        i = int(nav[k])
        hd = float(tr["true_heading"][i])
        a0, a1 = (float(v) for v in tr["azimuth"][k])
        out.append({
            "root": str(root), "point": i, "file": str(demo_dir(root) / "clouds" /
                                                     f"cloud_p{i}.npz"),
            "site": site, "true_xy": (float(tr["true_xy"][i, 0]), float(tr["true_xy"][i, 1])),
            "position": (float(trav.xy[i, 0]), float(trav.xy[i, 1])),
            "site_drive": (int(trav.site[i]), int(trav.drive[i])), "heading": hd,
            "heading_error": float(mosaic_heading_error(tr["heading"][i], hd)),
            "azimuth": None if a1 - a0 >= 360 else (a0 - hd, a1 - hd),
            "cloud_seed": seed * 1_000_003 + i, "size_px": 512, "seed": seed, "extent": extent})
    return out


def time_reference(root: Path, points: list[int], workers: int) -> tuple[float, float]:
    """Wall and CPU seconds of the previous path on ``points`` (a fresh pool, as before)."""
    from rovermap.navcam.products import register
    from rovermap.project import Project

    jobs = _jobs(root, points)
    c0, t0 = children_cpu() + time.process_time(), time.perf_counter()
    p = Project(root)
    try:
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                                 initializer=_reference_init) as ex:
            for fut in as_completed([ex.submit(reference_job, j) for j in jobs]):
                register(p, fut.result())
    finally:
        p.close()
    return time.perf_counter() - t0, children_cpu() + time.process_time() - c0


def time_now(root: Path, points: list[int], workers: int) -> tuple[float, float]:
    """Wall and CPU seconds of :func:`rovermap.demo.site.build_navcam` on ``points``."""
    from rovermap.demo.site import build_navcam, truth
    from rovermap.demo.terrain import Terrain
    from rovermap.project import Project

    p = Project(root)
    try:
        meta = p.get_meta("demo") or {}
        terrain = Terrain(int(meta["params"]["seed"]), meta["params"]["size"] * 0.25)
        c0, t0 = children_cpu() + time.process_time(), time.perf_counter()
        n = build_navcam(p, terrain, truth(root), seed=int(meta["params"]["seed"]),
                         progress=False, workers=workers, points=points)
        assert n == len(points), (n, len(points))
    finally:
        p.close()
    return time.perf_counter() - t0, children_cpu() + time.process_time() - c0


def run_cli(root: Path, *args: str) -> tuple[float, float, dict[str, Any]]:
    """``rovermap --data ROOT demo --no-serve ARGS`` in a subprocess: wall s, CPU s (it and
    its workers), and the demo meta it recorded."""
    from rovermap.project import Project

    cmd = [sys.executable, "-m", "rovermap", "--data", str(root), "demo", "--no-serve", *args]
    c0, t0 = children_cpu(), time.perf_counter()
    subprocess.run(cmd, check=True)
    wall, cpu = time.perf_counter() - t0, children_cpu() - c0
    p = Project(root)
    try:
        meta = p.get_meta("demo") or {}
    finally:
        p.close()
    return wall, cpu, meta


def print_phases(title: str, wall: float, cpu: float, meta: dict[str, Any], lo: str,
                 hi: str) -> None:
    timing = meta.get("timing", {})
    print(f"\n{title}  ({lo} at start, {hi} at end)")
    print(f"{'phase':<10} {'wall s':>8} {'CPU s':>8} {'CPU/wall':>8}")
    for ph in PHASES:
        if ph in timing:
            w, c = float(timing[ph]), float(timing.get(f"{ph}_cpu", float("nan")))
            print(f"{ph:<10} {w:>8.1f} {c:>8.1f} {c / w if w else float('nan'):>8.2f}")
    rest = wall - sum(float(timing[ph]) for ph in PHASES if ph in timing)
    print(f"{'(start-up)':<10} {rest:>8.1f}")
    print(f"{'total':<10} {wall:>8.1f} {cpu:>8.1f} {cpu / wall:>8.2f}   target {TARGET_S:.0f} s:"
          f" {'met' if wall < TARGET_S else 'MISSED'} ({wall / TARGET_S:.2f} of it)")


def base_site(base: Path | None, work: Path) -> tuple[Path, dict[str, Any]]:
    """A dense demo site without Navcam mosaics: ``base`` or built into ``work/base``."""
    from rovermap.demo.site import build_demo

    if base is not None:
        from rovermap.project import Project

        p = Project(base)
        try:
            return base, p.get_meta("demo") or {}
        finally:
            p.close()
    root = work / "base"
    print(f"building the dense site without mosaics into {root} ({load()}) ...", flush=True)
    p = build_demo(root, dense=True, navcam=False, progress=False)
    try:
        return root, p.get_meta("demo") or {}
    finally:
        p.close()


def copy_site(base: Path, dest: Path) -> Path:
    """A copy of the site (without clouds, mosaics or tiles of mosaics)."""
    shutil.copytree(base, dest, ignore=shutil.ignore_patterns("clouds", "navcam", "mosaic-*"))
    return dest


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="no full run: the per-location sample only (extrapolated)")
    ap.add_argument("--default", action="store_true", help="also time the default demo")
    ap.add_argument("--sample", type=int, default=12, help="locations in the sample")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--data", type=Path, help="work folder (default: a temporary one)")
    ap.add_argument("--base", type=Path, help="a dense site without mosaics, for --quick")
    ap.add_argument("--keep", action="store_true", help="keep the work folder")
    a = ap.parse_args()
    work = Path(a.data or tempfile.mkdtemp(prefix="rovermap-demo-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    print(f"rovermap demo benchmark: {os.cpu_count()} CPUs, work folder {work}")
    try:
        meta: dict[str, Any] = {}
        if not a.quick:
            lo = load()
            wall, cpu, meta = run_cli(work / "dense", "--dense")
            print_phases("rovermap demo --dense --no-serve", wall, cpu, meta, lo, load())
            base = work / "dense"
        else:
            base, meta = base_site(a.base, work)
        if a.default:
            lo = load()
            wall, cpu, m = run_cli(work / "default")
            print_phases("rovermap demo --no-serve", wall, cpu, m, lo, load())
        from rovermap.demo.site import truth

        nav = truth(base)["navcam_idx"]
        pick = np.unique(np.linspace(0, nav.size - 1, min(a.sample, nav.size)).astype(int))
        points = [int(nav[k]) for k in pick]
        print(f"\nper-location Navcam work, {len(points)} of {nav.size} locations, "
              f"{a.workers} worker processes")
        print(f"{'path':<10} {'wall s/loc':>10} {'CPU s/loc':>10} {'CPU/wall':>8}   load")
        res = {}
        for name, fn in (("reference", time_reference), ("now", time_now)):
            root = copy_site(base, work / f"sample-{name}")
            lo = load()
            w, c = fn(root, points, a.workers)
            res[name] = (w / len(points), c / len(points))
            print(f"{name:<10} {w / len(points):>10.2f} {c / len(points):>10.2f} "
                  f"{c / w:>8.2f}   {lo} -> {load()}", flush=True)
        (wr, cr), (wn, cn) = res["reference"], res["now"]
        print(f"{'ratio':<10} {wr / wn:>9.2f}x {cr / cn:>9.2f}x   (reference / now)")
        timing = meta.get("timing", {})
        early = [ph for ph in PHASES if ph in timing and ph != "navcam"]
        before = sum(float(timing[ph]) for ph in early)
        before_cpu = sum(float(timing.get(f"{ph}_cpu", timing[ph])) for ph in early)
        n, cores = int(nav.size), a.workers
        print(f"\ndense demo extrapolated: {before:.0f} s before the Navcam step (measured) + "
              f"{n} locations x {wn:.2f} s = {before + n * wn:.0f} s now "
              f"(reference {before + n * wr:.0f} s); target {TARGET_S:.0f} s")
        print(f"CPU-bound (idle cores, all {cores} busy): ({before_cpu:.0f} + {n} x {cn:.2f}) / "
              f"{cores} = {(before_cpu + n * cn) / cores:.0f} s now (reference "
              f"{(before_cpu + n * cr) / cores:.0f} s); the sample's CPU includes the pool's "
              "start-up (imports, terrain) once per worker")
        if "navcam" in timing:
            cpu_all = sum(float(timing.get(f"{ph}_cpu", 0.0)) for ph in PHASES)
            print(f"(the full run's Navcam step: {float(timing['navcam']) / n:.2f} s/location "
                  f"wall, {float(timing.get('navcam_cpu', 0.0)) / n:.2f} CPU s/location; its "
                  f"CPU-bound time on {cores} idle cores: {cpu_all:.0f} / {cores} = "
                  f"{cpu_all / cores:.0f} s)")
        print(json.dumps({"reference": res["reference"], "now": res["now"]}))
    finally:
        if not a.keep and a.data is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
