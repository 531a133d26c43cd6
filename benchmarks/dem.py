"""Benchmark: Navcam DEM + overhead image (rovermap.dem) versus the GIS user's tools.

    .venv/bin/python benchmarks/dem.py [--sizes 1000000 4000000] [--repeat 3] [--skip-scipy]

For each cloud size, one synthetic Navcam panorama (rovermap.navcam.synth over a rocky
terrain: dense near the rover, sparse far, occlusion shadows, range noise, spikes) is
subsampled to exactly N points and run through

* **rovermap**: ``dem_and_overhead`` (2 cm DEM = highest point per cell + NaN-aware 7 x 7
  median over the valid neighbours, and the 1 cm overhead image), best of ``--repeat``;
* **GIS**: ``gdal_grid -a maximum`` at 2 cm (GDAL's CLI on a CSV/VRT of the points, search
  circle of radius sqrt(2) cm around each cell centre, all CPUs), then
  ``scipy.ndimage.generic_filter(grid, np.nanmedian, size=7, mode="constant", cval=nan)``
  masked back to the cells that had data.  When gdal_grid on the full cloud would take more
  than ``--gdal-budget`` seconds (estimated from a 200,000-point subset), it runs on the subset
  only and its full-size time is extrapolated linearly (and printed as such).  The GIS side
  makes no overhead image (GDAL has no "intensity of the highest point" gridder), so the
  speed-up is DEM against DEM, with rovermap's DEM + overhead time beside it.

Also printed: agreement of rovermap's median with SciPy's on the same max grid (float32
rounding of the two-middle mean aside they must be equal), and of gdal_grid's maximum with
rovermap's gridding (they differ only where gdal_grid's circle reaches into a neighbour cell).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from rovermap import dem
from rovermap.navcam.synth import hemisphere_rocks, synthesize_cloud

SUBSET = 200_000


def make_cloud(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A Navcam-like cloud of exactly ``n`` points (a synthetic panorama, subsampled)."""
    rng = np.random.default_rng(seed)
    k = 60
    rocks = np.column_stack([rng.uniform(-14, 14, k), rng.uniform(-14, 14, k),
                             rng.uniform(0.05, 0.35, k)])
    h, a = hemisphere_rocks(rocks, slope=(0.02, -0.01))
    px = 256
    while True:  # the panorama has ~8 points per pixel**2 x 10 pointings; grow until enough
        pts, inten = synthesize_cloud(h, a, (0.3, -0.2), 30.0, seed=seed, size_px=px,
                                      workers=os.cpu_count() or 1)
        if len(pts) >= n:
            break
        px = int(px * np.sqrt(n / len(pts)) * 1.05) + 1
    pick = np.sort(rng.choice(len(pts), n, replace=False))
    return pts[pick], inten[pick]


def best(fn, repeat: int) -> tuple[float, float, object]:
    """(best wall seconds, CPU seconds of that run summed over threads, result)."""
    out, t_best, c_best = None, float("inf"), float("nan")
    for _ in range(repeat):
        c = time.process_time()
        t = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t
        if dt < t_best:
            t_best, c_best = dt, time.process_time() - c
    return t_best, c_best, out


def gdal_grid(points: np.ndarray, work: Path) -> tuple[float, np.ndarray]:
    """Run ``gdal_grid -a maximum`` at 2 cm on ``points``; (seconds, grid with NaN)."""
    import rasterio

    csv = work / "pts.csv"
    np.savetxt(csv, points, delimiter=",", header="x,y,z", comments="", fmt="%.5f")
    (work / "pts.vrt").write_text(
        '<OGRVRTDataSource><OGRVRTLayer name="pts"><SrcDataSource>pts.csv</SrcDataSource>'
        '<GeometryType>wkbPoint</GeometryType><GeometryField encoding="PointFromColumns" '
        'x="x" y="y" z="z"/></OGRVRTLayer></OGRVRTDataSource>')
    out = work / "grid.tif"
    out.unlink(missing_ok=True)
    cmd = ["gdal_grid", "-q", "--config", "GDAL_NUM_THREADS", "ALL_CPUS",
           "-a", "maximum:radius1=0.014143:radius2=0.014143:nodata=-32767",
           "-txe", "-15", "15", "-tye", "15", "-15", "-outsize", "1500", "1500",
           "-ot", "Float32", "-of", "GTiff", "-l", "pts", str(work / "pts.vrt"), str(out)]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=work)
    dt = time.perf_counter() - t
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with rasterio.open(out) as ds:
            g = ds.read(1)
    return dt, np.where(g == -32767, np.nan, g).astype(np.float32)


def scipy_median(grid: np.ndarray) -> tuple[float, np.ndarray]:
    from scipy import ndimage

    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows
        m = ndimage.generic_filter(grid.astype(np.float64), np.nanmedian, size=7,
                                   mode="constant", cval=np.nan)
    m = np.where(np.isnan(grid), np.nan, m)
    return time.perf_counter() - t, m


def run(n: int, repeat: int, gdal_budget: float, skip_scipy: bool, work: Path) -> None:
    t = time.perf_counter()
    pts, inten = make_cloud(n)
    r = np.hypot(pts[:, 0], pts[:, 1])
    print(f"\n== {n:,} points, load average {os.getloadavg()[0]:.1f} "
          f"(synthesised in {time.perf_counter() - t:.1f} s; "
          f"range quartiles {np.percentile(r, 25):.1f} / {np.median(r):.1f} / "
          f"{np.percentile(r, 75):.1f} m) ==")
    dem.dem_and_overhead(pts[:1000], inten[:1000])  # warm-up (thread pool, page faults)
    t_both, c_both, (d, img) = best(lambda: dem.dem_and_overhead(pts, inten), repeat)
    t_dem, c_dem, _ = best(lambda: dem.height_map(pts), repeat)
    t_grid, c_grid, g = best(lambda: dem.height_map(pts, median=0), repeat)
    t_med, c_med, _ = best(lambda: dem.median_filter_valid(g), repeat)
    t_ovr, c_ovr, _ = best(lambda: dem.overhead_image(pts, inten), repeat)
    valid = int((~np.isnan(d)).sum())
    print(f"valid 2 cm cells: {valid:,} of 2,250,000; overhead 1 cm pixels: "
          f"{int((img[..., -1] > 0).sum()):,}")

    # the GIS pipeline
    sub = pts[np.random.default_rng(1).choice(n, min(SUBSET, n), replace=False)]
    t_sub, _ = gdal_grid(sub, work)
    est = t_sub * n / len(sub)
    if est <= gdal_budget:
        t_gg, gg = gdal_grid(pts, work)
        gg_note = "measured on all points"
    else:
        t_gg, gg = est, None
        gg_note = f"EXTRAPOLATED from {len(sub):,} points ({t_sub:.2f} s) x {n / len(sub):g}"
    if skip_scipy:
        t_sp, sp = float("nan"), None
    else:
        t_sp, sp = scipy_median(g)

    rows = [
        ("gridding (highest point per 2 cm cell)", t_grid, c_grid, t_gg),
        ("NaN-aware 7x7 median over valid cells", t_med, c_med, t_sp),
        ("DEM total (height_map)", t_dem, c_dem, t_gg + t_sp),
        ("overhead image (1 cm, intensity of the winner)", t_ovr, c_ovr, float("nan")),
        ("DEM + overhead image (dem_and_overhead)", t_both, c_both, float("nan")),
    ]
    print(f"{'step':48s} {'rovermap':>9s} {'(CPU)':>8s} {'GIS':>9s} {'speed-up':>9s}")
    for name, a, c, b in rows:
        su = f"{b / a:8.0f}x" if np.isfinite(b) and a > 0 else "      n/a"
        bs = f"{b:8.3f}s" if np.isfinite(b) else "      n/a"
        print(f"{name:48s} {a:8.3f}s {c:7.3f}s {bs} {su}")
    print(f"  gdal_grid -a maximum: {gg_note}; GIS median: scipy generic_filter(np.nanmedian)"
          + (" (skipped)" if skip_scipy else ""))
    if n == 1_000_000:
        print(f"  target: 1 M points to DEM + overhead image in < 0.5 s on 2 cores -> "
              f"{'MET' if t_both < 0.5 else 'NOT MET'} ({t_both:.3f} s wall, {c_both:.3f} s "
              f"CPU; load average now {os.getloadavg()[0]:.1f})")
    if sp is not None:
        ours = dem.median_filter_valid(g)
        both = ~np.isnan(ours)
        diff = np.abs(ours[both].astype(np.float64) - sp[both])
        print(f"  median agreement with SciPy: {np.mean(diff == 0) * 100:.3f} % bit-equal, "
              f"max |diff| {diff.max():.2e} m (float32 mean of the two middle values)")
    if gg is not None:
        both = ~np.isnan(gg) & ~np.isnan(g)
        same = np.abs(gg[both] - g[both]) < 1e-4
        print(f"  gdal_grid maximum vs rovermap gridding: {same.mean() * 100:.1f} % of common "
              f"cells equal; gdal_grid has {int((~np.isnan(gg)).sum()):,} cells with data "
              f"(its circle reaches into neighbours)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1_000_000, 4_000_000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--gdal-budget", type=float, default=90.0,
                    help="run gdal_grid on all points only if it should take at most this")
    ap.add_argument("--skip-scipy", action="store_true", help="skip the ~30 s SciPy median")
    args = ap.parse_args()
    if shutil.which("gdal_grid") is None:
        print("gdal_grid not found (apt-get install gdal-bin)", file=sys.stderr)
        return 1
    print(f"rovermap.dem benchmark: {os.cpu_count()} CPUs, numpy {np.__version__}, "
          f"load average {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            run(n, args.repeat, args.gdal_budget, args.skip_scipy, Path(tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
