"""Tile serving throughput: `rovermap serve` beside nginx on the same tile folder, same run.

Loads each server with 64 concurrent connections on 127.0.0.1 (Debian's `wrk`, random tile URLs
from a synthetic pyramid of real WebP tiles) and prints requests/s and p50/p99 latency for both,
and rovermap's share of nginx's rate.  Target (issue 2): at least a quarter of nginx's rate and a
p99 under 25 ms.

    .venv/bin/python benchmarks/serve.py [--duration 10] [--tiles 4000] [--quick]
"""

from __future__ import annotations

import argparse
import io
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.conftest import free_port, make_project, running_server  # noqa: E402

from rovermap.deploy import nginx_config  # noqa: E402
from rovermap.layers import tile_url  # noqa: E402

BUILD = "bbench000001"

LUA = """
local paths = {}
for line in io.lines("%s") do paths[#paths + 1] = line end
math.randomseed(%d)
request = function() return wrk.format("GET", paths[math.random(#paths)]) end
"""


def make_tiles(root: Path, n: int) -> list[str]:
    """``n`` WebP tiles of textured noise (about 10-20 kB each, like basemap tiles)."""
    rng = np.random.default_rng(0)
    variants = []
    for _ in range(32):
        base = rng.normal(128, 40, (64, 64)).clip(0, 255).astype(np.uint8)
        img = Image.fromarray(base).resize((256, 256), Image.Resampling.BICUBIC)
        buf = io.BytesIO()
        img.save(buf, "WEBP", quality=80)
        variants.append(buf.getvalue())
    urls = []
    side = int(np.ceil(np.sqrt(n)))
    z = 9
    for i in range(n):
        x, y = i % side, i // side
        d = root / "tiles" / "base" / BUILD / str(z) / str(x)
        d.mkdir(parents=True, exist_ok=True)
        (d / f"{y}.webp").write_bytes(variants[i % len(variants)])
        urls.append(tile_url("base", BUILD, "webp").format(z=z, x=x, y=y))
    return urls


def wrk(url: str, script: Path, duration: int) -> dict[str, float]:
    out = subprocess.run(
        ["wrk", "-t2", "-c64", f"-d{duration}s", "--latency", "-s", str(script), url],
        capture_output=True, text=True, check=True).stdout

    def ms(label: str) -> float:
        m = re.search(rf"^\s*{label}\s+([\d.]+)(us|ms|s)\s*$", out, re.M)
        if not m:
            return float("nan")
        v, unit = float(m.group(1)), m.group(2)
        return v / 1000 if unit == "us" else v * 1000 if unit == "s" else v

    rps = float(re.search(r"Requests/sec:\s+([\d.]+)", out).group(1))  # type: ignore[union-attr]
    non2xx = re.search(r"Non-2xx or 3xx responses:\s+(\d+)", out)
    return {"rps": rps, "p50": ms("50%"), "p99": ms("99%"),
            "errors": float(non2xx.group(1)) if non2xx else 0.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=int, default=10)
    ap.add_argument("--tiles", type=int, default=4000)
    ap.add_argument("--quick", action="store_true", help="3 s per run")
    args = ap.parse_args()
    duration = 3 if args.quick else args.duration
    for tool in ("wrk", "nginx"):
        if not (shutil.which(tool) or os.path.exists(f"/usr/sbin/{tool}")):
            sys.exit(f"benchmarks/serve.py needs Debian's {tool} (make test installs it)")
    nginx_bin = shutil.which("nginx") or "/usr/sbin/nginx"
    tmp = Path(tempfile.mkdtemp(prefix="rovermap-serve-bench-"))
    try:
        root = tmp / "site"
        proj = make_project(root, n=50)
        # one registered build of layer "base" (tile URLs carry the build: rovermap.layers)
        proj.add_layer("base", "Base", "image", {"kind": "image", "ext": "webp",
                                                 "tile_size": 256, "max_zoom": 9,
                                                 "extent": [0, 0, 1, 1], "build": BUILD})
        proj.close()
        urls = make_tiles(root, args.tiles)
        (tmp / "urls.txt").write_text("\n".join(urls) + "\n")
        script = tmp / "random.lua"
        script.write_text(LUA % (tmp / "urls.txt", random.randrange(1 << 30)))
        results: dict[str, dict[str, float]] = {}

        # nginx on the same folder (the configuration `rovermap deploy nginx` writes).
        port = free_port()
        prefix = tmp / "nginx"
        prefix.mkdir()
        conf = prefix / "nginx.conf"
        conf.write_text(nginx_config(root, listen=f"127.0.0.1:{port}",
                                     upstream="127.0.0.1:9", prefix=prefix, conf=conf,
                                     user="root" if os.geteuid() == 0 else None))
        proc = subprocess.Popen([nginx_bin, "-p", str(prefix), "-c", str(conf),
                                 "-g", "daemon off;"])
        try:
            for _ in range(100):
                try:
                    httpx.get(f"http://127.0.0.1:{port}{urls[0]}")
                    break
                except httpx.HTTPError:
                    time.sleep(0.05)
            results["nginx"] = wrk(f"http://127.0.0.1:{port}", script, duration)
        finally:
            proc.terminate()
            proc.wait(10)
        for workers in (1, 2):
            with running_server(root, workers=workers) as url:
                httpx.get(url + urls[0])
                results[f"rovermap serve --workers {workers}"] = wrk(url, script, duration)

        ref = results["nginx"]["rps"]
        cols = ("req/s", "p50 ms", "p99 ms", "x nginx", "non-2xx")
        print(f"{'server':<28} {cols[0]:>10}" + "".join(f" {c:>8}" for c in cols[1:]))
        for name, r in results.items():
            print(f"{name:<28} {r['rps']:>10.0f} {r['p50']:>8.2f} {r['p99']:>8.2f} "
                  f"{r['rps'] / ref:>8.3f} {r['errors']:>8.0f}")
        best = max((r for k, r in results.items() if k != "nginx"), key=lambda r: r["rps"])
        ok = best["rps"] >= ref / 4 and best["p99"] < 25
        print(f"target (>= 0.25 x nginx, p99 < 25 ms): {'met' if ok else 'NOT met'} "
              f"({best['rps'] / ref:.3f} x, p99 {best['p99']:.2f} ms); "
              f"{args.tiles} tiles, 64 connections, wrk -t2, {duration} s each")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
