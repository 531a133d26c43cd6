"""A first map in a minute: how soon `rovermap demo` on an empty folder shows a map.

Starts ``rovermap demo`` (the whole CLI, as a user would) on an empty temporary folder, polls
its server and prints the seconds from the start to:

* server   ``GET /api/site`` answers
* basemap  the image layer's first tile (z 0) is served
* traverse ``GET /api/traverse`` has points
* full     the basemap layer is the full-resolution build (its tile URL changed from the
           preview's; at once when no preview is built)
* mosaic   the first Navcam mosaic is listed (``GET /api/mosaics``)
* mosaics  all of them (``demo_progress`` stage ``done``)

beside the same figures for the reference, ``rovermap demo --no-preview`` (the behaviour
before previews: serve once the full basemap is built; mosaics in the background), stopped
at its first mosaic unless ``--reference-all``.  ``--reference wait`` uses ``--wait`` (HEAD
before session 4: everything built before serving) instead, ``none`` skips it.

    .venv/bin/python benchmarks/first_map.py [--size 8192] [--reference no-preview]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

MARKS = ("server", "basemap", "traverse", "full", "mosaic", "mosaics")
TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _cpu(pid: int) -> float:
    """CPU seconds (user + system, all threads) of a live process so far (Linux /proc)."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return float("nan")
    return (int(f[11]) + int(f[12])) / TICK


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _get(url: str, timeout: float = 5.0) -> Any:
    with urllib.request.urlopen(url, timeout=timeout) as r:
        body = r.read()
    return json.loads(body) if r.headers.get_content_type() == "application/json" else body


def _image_layer(base: str) -> dict[str, Any] | None:
    layers = _get(f"{base}/api/layers")
    return next((lay for lay in layers if lay["kind"] == "image"), None)


def run(args: list[str], *, size: int, until: str, limit_s: float,
        preview: bool = True) -> dict[str, float]:
    """Seconds from start to each mark (missing: not reached before ``until`` or the limit)."""
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="first_map_") as tmp:
        cmd = [sys.executable, "-m", "rovermap", "--data", str(Path(tmp) / "data"), "-q",
               "demo", "--size", str(size), "--port", str(port), *args]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                start_new_session=True)
        first_url = None
        try:
            while time.perf_counter() - t0 < limit_s and until not in out:
                if proc.poll() is not None:
                    raise SystemExit(f"rovermap demo exited with {proc.returncode}: {cmd}")
                now = time.perf_counter() - t0
                try:
                    site = _get(f"{base}/api/site")
                except (urllib.error.URLError, ConnectionError, TimeoutError, OSError):
                    time.sleep(0.25)
                    continue
                if "server" not in out:
                    out["server"] = now
                    out["cpu_server"] = _cpu(proc.pid)  # all of it spent before serving
                lay = _image_layer(base)
                if lay is not None:
                    url = lay["tile_url"].format(z=0, x=0, y=0)
                    if "basemap" not in out:
                        with contextlib.suppress(urllib.error.HTTPError):
                            _get(f"{base}{url}")
                            out["basemap"] = now
                            first_url = url
                            if not preview:
                                out["full"] = now
                    built = (site.get("demo_progress") or {}).get("stage")
                    if "basemap" in out and "full" not in out and (
                            url != first_url or built in ("navcam", "done")):
                        out["full"] = now
                if "traverse" not in out and _get(f"{base}/api/traverse")["n"] > 0:
                    out["traverse"] = now
                if "mosaic" not in out and _get(f"{base}/api/mosaics"):
                    out["mosaic"] = now
                if (site.get("demo_progress") or {}).get("stage") == "done" and "mosaic" in out:
                    out["mosaics"] = now
                    out["n_mosaics"] = float(len(_get(f"{base}/api/mosaics")))
                time.sleep(0.25)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=8192)
    ap.add_argument("--reference", choices=("no-preview", "wait", "none"), default="no-preview")
    ap.add_argument("--reference-all", action="store_true",
                    help="Run the reference until all mosaics are in (default: first mosaic).")
    ap.add_argument("--limit", type=float, default=1800.0, help="Give up after (s).")
    ap.add_argument("--until", choices=MARKS, default="mosaics",
                    help="Stop the demo run at this mark.")
    ap.add_argument("--reference-first", action="store_true",
                    help="Run the reference before the demo (load drifts on a shared machine).")
    a = ap.parse_args()
    print(f"first_map: `rovermap demo --size {a.size}` on an empty folder, {os.cpu_count()} "
          f"CPUs, load average {os.getloadavg()[0]:.1f}", flush=True)
    rows: dict[str, dict[str, float]] = {}
    order = ["demo", "ref"][::-1 if a.reference_first else 1]
    for which in order:
        if which == "demo":
            rows["demo"] = run([], size=a.size, until=a.until, limit_s=a.limit)
            rows["demo"]["load"] = os.getloadavg()[0]
            print(f"  demo: {rows['demo']}", flush=True)
        elif a.reference != "none":
            until = "mosaics" if a.reference_all or a.reference == "wait" else "mosaic"
            name = f"--{a.reference}"
            rows[name] = run([name], size=a.size, until=until, limit_s=a.limit, preview=False)
            rows[name]["load"] = os.getloadavg()[0]
            print(f"  {name}: {rows[name]}", flush=True)
    rows = {k: rows[k] for k in sorted(rows, key=lambda k: k != "demo")}
    print(f"\n{'seconds to':<10}" + "".join(f"{k:>12}" for k in rows)
          + ("   ratio" if len(rows) == 2 else ""))
    for m in (*MARKS, "cpu_server", "load"):
        vals = [r.get(m) for r in rows.values()]
        line = f"{m:<10}" + "".join(f"{v:12.1f}" if v is not None else f"{'-':>12}"
                                    for v in vals)
        if len(vals) == 2 and vals[0] and vals[1]:
            line += f"   {vals[1] / vals[0]:5.1f}x"
        print(line)
    n = rows["demo"].get("n_mosaics")
    print(f"(cpu_server: CPU seconds the demo process spent before serving; load: 1-minute "
          f"load average at the end of each run; mosaics: {int(n) if n else '?'})")


if __name__ == "__main__":
    main()
