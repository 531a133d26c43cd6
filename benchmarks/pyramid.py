"""Benchmark: rovermap's basemap pyramid builder against plain ``vips dzsave``.

Generates a textured single-band 8-bit image (HiRISE RED-like; multi-scale smoothed noise
tiled with libvips and perturbed by fresh Gaussian noise, so no two tiles are equal) as an
uncompressed tiled GeoTIFF in a Mars equirectangular CRS (generation not timed), then cuts it
into 256-pixel tiles

* with Debian's ``vips dzsave`` CLI (google layout, no overlap, one-tile depth), and
* with ``rovermap.pyramid.build_pyramid`` (the same through pyvips + the z/x/y renaming,
  pyramid.json, atomic rename),

on the same input, in the same run and the same tile format (JPEG Q85 for the comparison;
WebP Q80 reported too).  Each build runs as its own subprocess; its peak memory is that
child's ``ru_maxrss`` (``os.wait4``).  Prints megapixels/second, the ratio, peak memory and
the time extrapolated to the paper's 7.89-gigapixel map (60763 x 129774).

Reference on this machine: ``vips dzsave`` cuts 1 gigapixel into JPEG tiles in about 21 s with
140 MiB peak.  Target (issue 15): rovermap <= 1.0x ``vips dzsave`` wall time at 1 gigapixel and
the 7.89 Gpx map under 150 s extrapolated, peak memory under 1 GiB.

    .venv/bin/python benchmarks/pyramid.py                  # 1000 megapixels
    .venv/bin/python benchmarks/pyramid.py --megapixels 50  # quick run
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

PAPER_PIXELS = 60763 * 129774


def _texture(n: int, seed: int) -> Any:
    """A periodic n x n multi-scale texture (Gaussian-filtered noise, filtered by FFT)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    f = np.fft.fftfreq(n)
    f2 = f[:, None] ** 2 + f[None, :] ** 2
    gain = sum(amp * np.sqrt(sig) * np.exp(-2 * np.pi ** 2 * sig ** 2 * f2)
               for sig, amp in ((64, 1.0), (16, 0.5), (4, 0.25), (1, 0.15)))
    base = np.fft.ifft2(np.fft.fft2(rng.standard_normal((n, n))) * gain).real
    base = (base - base.mean()) / base.std()
    return np.clip(128 + 40 * base, 0, 255).astype(np.uint8)


def generate(path: Path, width: int, height: int) -> None:
    """A textured 8-bit GeoTIFF (tiled, uncompressed), streamed by libvips.

    Three periodic textures of coprime sizes (2048, 1531, 509 px) are replicated and mixed, so
    the pattern does not repeat within the image and no two tiles are equal.
    """
    import warnings

    import pyvips
    import rasterio

    from rovermap.body import MARS, equirectangular_crs
    from rovermap.raster import north_up

    ims = []
    for n, seed in ((2048, 1), (1531, 2), (509, 3)):
        t = pyvips.Image.new_from_memory(_texture(n, seed).tobytes(), n, n, 1, "uchar")
        ims.append(t.replicate(math.ceil(width / n), math.ceil(height / n))
                   .crop(0, 0, width, height))
    img = ((ims[0].cast("ushort") * 2 + ims[1] + ims[2]) >> 2).cast("uchar")
    img.tiffsave(str(path), tile=True, tile_width=256, tile_height=256, compression="none",
                 bigtiff=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with rasterio.open(path, "r+") as ds:  # make it a GeoTIFF (Gale crater, 0.25 m/px)
            ds.crs = equirectangular_crs(MARS, 0.0).to_wkt()
            ds.transform = north_up(8_142_406.0, -276_455.0, 0.25)


def run(cmd: list[str], label: str) -> tuple[float, float, int, str]:
    """Run ``cmd`` under ``/usr/bin/time``; return (wall s, CPU s, peak RSS bytes, stdout).

    (``ru_maxrss`` of a child forked straight from this Python process would include this
    process's own RSS at fork time, so the small ``time`` binary forks the child instead.)
    """
    t0 = time.perf_counter()
    p = subprocess.run(["/usr/bin/time", "-f", "MAXRSS_KB=%M CPU=%U+%S", *cmd],
                       capture_output=True,
                       text=True, check=False)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{label} failed ({p.returncode}): {p.stderr[-2000:]}")
    line = [ln for ln in p.stderr.splitlines() if ln.startswith("MAXRSS_KB=")][-1]
    kb, cpu = line.split()
    user, sys_ = cpu.split("=")[1].split("+")
    return dt, float(user) + float(sys_), int(kb.split("=")[1]) * 1024, p.stdout


def tree_stats(root: Path) -> tuple[int, int]:
    n = size = 0
    for dirpath, _, files in os.walk(root):
        for f in files:
            if f.endswith((".jpg", ".webp", ".png")) and f != "blank.png":
                n += 1
                size += os.path.getsize(os.path.join(dirpath, f))
    return n, size


ROVERMAP_CHILD = """
import sys, time
from pathlib import Path
t0 = time.perf_counter()
from rovermap.pyramid import PyramidOptions, build_pyramid
t1 = time.perf_counter()
info = build_pyramid(Path(sys.argv[1]), Path(sys.argv[2]),
                     PyramidOptions(fmt=sys.argv[3], quality=int(sys.argv[4]), progress=False))
t2 = time.perf_counter()
print(f"import {t1 - t0:.2f} s, build {t2 - t1:.2f} s, max_zoom {info['max_zoom']}")
"""


PYVIPS_CHILD = """
import sys, pyvips
im = pyvips.Image.new_from_file(sys.argv[1], access="sequential")
opts = {"Q": int(sys.argv[4])} if sys.argv[3] != "webp" else {"Q": int(sys.argv[4]),
                                                             "effort": int(sys.argv[5])}
im.dzsave(sys.argv[2], layout="google", tile_size=256, overlap=0, depth="onetile",
          suffix="." + ("jpg" if sys.argv[3] == "jpeg" else sys.argv[3])
          + "[" + ",".join(f"{k}={v}" for k, v in opts.items()) + "]",
          background=[0], skip_blanks=-1, keep="none")
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--megapixels", type=float, default=1000.0,
                    help="size of the generated image (default 1000 = 1 gigapixel)")
    ap.add_argument("--no-webp", action="store_true", help="skip the WebP runs")
    ap.add_argument("--repeat", type=int, default=2,
                    help="JPEG runs of each builder (alternating order; best is kept)")
    ap.add_argument("--no-pyvips", action="store_true",
                    help="skip the plain pyvips dzsave baseline (libvips 8.18 of pyvips-binary)")
    ap.add_argument("--tmp", default="/tmp", help="parent folder of the temporary work dir")
    args = ap.parse_args()

    import pyvips

    npix_target = args.megapixels * 1e6
    # the paper's map aspect (60763 x 129774), width a multiple of 256
    width = max(256, round(math.sqrt(npix_target * 60763 / 129774)))
    height = max(256, round(npix_target / width))
    npix = width * height
    vips_version = subprocess.run(["vips", "--version"], capture_output=True, text=True
                                  ).stdout.strip()
    print(f"image: {width} x {height} = {npix / 1e6:.1f} Mpx, 1 band uint8, tiled TIFF")
    print(f"reference CLI: {vips_version} (Debian libvips-tools); "
          f"pyvips {pyvips.__version__} with libvips "
          f"{pyvips.version(0)}.{pyvips.version(1)}.{pyvips.version(2)} (pyvips-binary)")
    print(f"cpus: {os.cpu_count()}, load average {os.getloadavg()[0]:.1f} (other work on the "
          "machine skews wall times; CPU seconds are reported too)")
    work = Path(tempfile.mkdtemp(prefix="rovermap-bench-", dir=args.tmp))
    try:
        src = work / "texture.tif"
        t0 = time.perf_counter()
        generate(src, width, height)
        print(f"generated {src.stat().st_size / 2**20:.0f} MiB in "
              f"{time.perf_counter() - t0:.1f} s (not timed)")
        from rovermap.pyramid import WEBP_EFFORT

        results: dict[str, tuple[float, float, int, int, int]] = {}
        formats = [("jpeg", "jpg", 85, args.repeat)]
        if not args.no_webp:
            formats.append(("webp", "webp", 80, 1))
        for fmt, ext, q, repeat in formats:
            suffix = f".{ext}[Q={q}" + (f",effort={WEBP_EFFORT}]" if fmt == "webp" else "]")
            vips_cmd = ["vips", "dzsave", str(src), str(work / "vips-out"), "--layout",
                        "google", "--tile-size", "256", "--overlap", "0", "--depth",
                        "onetile", "--suffix", suffix, "--strip", "--background", "0",
                        "--skip-blanks", "-1"]
            rm_cmd = [sys.executable, "-c", ROVERMAP_CHILD, str(src),
                      str(work / "layers" / "rovermap-out"), fmt, str(q)]
            pv_cmd = [sys.executable, "-c", PYVIPS_CHILD, str(src), str(work / "pyvips-out"),
                      fmt, str(q), str(WEBP_EFFORT)]
            for i in range(repeat):  # rotate the order; keep the best of each
                order = [("vips dzsave", vips_cmd, work / "vips-out"),
                         ("rovermap", rm_cmd, work / "layers"),
                         ("pyvips dzsave", pv_cmd, work / "pyvips-out")]
                if args.no_pyvips:
                    order = order[:2]
                k = i % len(order)
                for label, cmd, out in order[k:] + order[:k]:
                    dt, cpu, rss, msg = run(cmd, label)
                    n, size = tree_stats(out)
                    shutil.rmtree(out)
                    key = f"{label} {fmt}"
                    print(f"  run {i + 1}: {key:<18} {dt:7.2f} s  cpu {cpu:7.2f} s  "
                          f"{rss / 2**20:5.0f} MiB"
                          + (f"  ({msg.strip()})" if msg.strip() else ""), flush=True)
                    best = results.get(key)
                    if best is None:
                        results[key] = (dt, cpu, rss, n, size)
                    else:  # best wall and best CPU time, highest peak memory
                        results[key] = (min(dt, best[0]), min(cpu, best[1]),
                                        max(rss, best[2]), n, size)
        print()
        print(f"best of {args.repeat} (JPEG), 1 (WebP effort {WEBP_EFFORT}); peak = max over runs;"
              f" load average now {os.getloadavg()[0]:.1f} on {os.cpu_count()} cpus")
        print(f"{'build':<22}{'wall s':>9}{'Mpx/s':>9}{'cpu s':>9}{'peak MiB':>10}"
              f"{'tiles':>8}{'MiB out':>9}{'7.89 Gpx (min)':>16}")
        for name, (dt, cpu, rss, n, size) in results.items():
            print(f"{name:<22}{dt:>9.2f}{npix / 1e6 / dt:>9.1f}{cpu:>9.1f}{rss / 2**20:>10.0f}"
                  f"{n:>8}{size / 2**20:>9.0f}{dt * PAPER_PIXELS / npix / 60:>16.1f}")
        print()
        for fmt, *_ in formats:
            rm, vp = results[f"rovermap {fmt}"], results[f"vips dzsave {fmt}"]
            print(f"ratio rovermap / vips dzsave ({fmt}): wall {rm[0] / vp[0]:.3f}, "
                  f"cpu {rm[1] / vp[1]:.3f} (target <= 1.0 for jpeg)")
            if f"pyvips dzsave {fmt}" in results:
                pv = results[f"pyvips dzsave {fmt}"]
                print(f"ratio rovermap / plain pyvips dzsave ({fmt}): wall {rm[0] / pv[0]:.3f}, "
                      f"cpu {rm[1] / pv[1]:.3f} (rovermap's own overhead)")
        peak = max(v[2] for k, v in results.items() if k.startswith("rovermap"))
        print(f"rovermap peak memory: {peak / 2**20:.0f} MiB (target < 1024 MiB)")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
