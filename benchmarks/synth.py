"""Navcam cloud synthesis for the demo: terrain grids (``sample=``) vs the exact march.

The demo synthesises one stereo cloud per Navcam location over its procedural terrain
(:class:`rovermap.demo.terrain.Terrain`), which dominates the dense demo's build (300+
locations).  For the same locations (a full 360-degree panorama and a partial 90-degree
one, 512 px frames as the demo) this runs :func:`rovermap.navcam.synth.synthesize_cloud`

* **exact** (the reference): terrain height at every march sample, albedo at every hit;
* **grids**: ``sample=terrain.sample``, the terrain evaluated once on the near-to-far grids
  and read bilinearly (the demo's setting);

and prints CPU seconds per location (process time, all threads: steadier than wall time on a
shared machine; wall seconds beside), the speed-up, and how far the two clouds' 2 cm DEMs
(``rovermap.dem.height_map``) differ (median and 95th percentile of |dz| over cells both
have, within 8 m of the rover), plus the coverage ratio.  Then the dense demo's cloud
synthesis time extrapolated over its locations on two worker processes.

    .venv/bin/python benchmarks/synth.py [--size-px 512] [--repeat 1] [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rovermap import dem
from rovermap.demo.terrain import Terrain
from rovermap.navcam.synth import synthesize_cloud

DENSE_LOCATIONS = 395
"""Navcam locations of ``rovermap demo --dense`` (47 along the traverse + the campaign)."""


def run(terrain: Terrain, grids: bool, azimuth: tuple[float, float] | None, size_px: int,
        repeat: int) -> tuple[float, float, np.ndarray]:
    best, wall, pts = float("inf"), float("inf"), np.zeros((0, 3))
    for _ in range(repeat):
        t, w = time.process_time(), time.perf_counter()
        pts, _ = synthesize_cloud(terrain.height, terrain.albedo, (40.0, -25.0), 30.0, seed=5,
                                  size_px=size_px, azimuth_range=azimuth,
                                  sample=terrain.sample if grids else None)
        best = min(best, time.process_time() - t)
        wall = min(wall, time.perf_counter() - w)
    return best, wall, pts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size-px", type=int, default=512)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="256 px frames")
    a = ap.parse_args()
    size = 256 if a.quick else a.size_px
    terrain = Terrain(0, 2048.0)
    print(f"cloud synthesis, {size} px frames, best of {a.repeat}")
    print(f"{'panorama':<10} {'exact cpu s':>11} {'grids cpu s':>11} {'speed-up':>8} "
          f"{'wall s':>13} {'|dz| med':>9} {'|dz| p95':>9} {'cover':>6}")
    per_loc = []
    for name, az in (("360 deg", None), ("90 deg", (-45.0, 45.0))):
        te, we, pe = run(terrain, False, az, size, a.repeat)
        tg, wg, pg = run(terrain, True, az, size, a.repeat)
        ge, gg = dem.height_map(pe), dem.height_map(pg)
        rows, cols = np.indices(ge.shape)
        both = np.isfinite(ge) & np.isfinite(gg) & (np.hypot(rows - 750, cols - 750) < 400)
        dz = np.abs(ge - gg)[both]
        cover = np.isfinite(gg).sum() / max(1, np.isfinite(ge).sum())
        print(f"{name:<10} {te:>11.2f} {tg:>11.2f} {te / tg:>7.1f}x {we:>6.1f}/{wg:<6.1f} "
              f"{np.median(dz):>9.4f} "
              f"{np.percentile(dz, 95):>9.4f} {cover:>6.3f}")
        per_loc.append((te, tg))
    te, tg = (float(np.mean([p[i] for p in per_loc])) for i in (0, 1))
    n = DENSE_LOCATIONS
    print(f"dense demo, {n} locations on 2 cores (mean of the two panoramas): exact "
          f"{n * te / 2 / 60:.1f} min, grids {n * tg / 2 / 60:.1f} min of cloud synthesis CPU")


if __name__ == "__main__":
    main()
