"""The demo's reported-vs-true error before and after correcting every Navcam location.

Every Navcam location (3+ stereo pairs) of the demo traverse is dropped on its ground-truth
position through the real server (`POST /api/corrections`, exactly what the map sends when a
dragged location is dropped), oldest first as a geologist works; the corrected path the server
then serves is compared with the ground truth over every traverse point.  Translation-only
correction (each point moved with its previous anchor) is printed beside it as the reference.

    .venv/bin/python benchmarks/demo_correction.py [--data DIR] [--long] [--quick]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.conftest import running_server  # noqa: E402

from rovermap.demo import truth  # noqa: E402
from rovermap.demo.site import build_demo  # noqa: E402
from rovermap.fabric import translate_only  # noqa: E402


def stats(err: np.ndarray) -> str:
    return (f"RMS {np.sqrt(np.mean(err ** 2)):8.3f}  p95 {np.percentile(err, 95):8.3f}  "
            f"max {err.max():8.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, help="an existing demo project (default: build one)")
    ap.add_argument("--long", action="store_true", help="the Opportunity-scale traverse")
    ap.add_argument("--quick", action="store_true", help="a 1024 px demo")
    args = ap.parse_args()
    tmp = None
    data = args.data
    if data is None:
        tmp = Path(tempfile.mkdtemp(prefix="rovermap-demo-correction-"))
        data = tmp / "site"
        build_demo(data, size=1024 if args.quick else 4096, long=args.long, navcam=False,
                   progress=False)
    try:
        t = truth(data)
        true_xy = t["true_xy"]
        with running_server(data, workers=1) as url, \
                httpx.Client(timeout=30, headers={"Origin": url}) as c:
            tr = c.get(f"{url}/api/traverse").json()
            reported = np.array(tr["reported"]).reshape(-1, 2)
            locations = [i for i, p in enumerate(tr["pairs"]) if p >= 3]
            version = tr["version"]
            t0 = time.perf_counter()
            for i in locations:
                r = c.post(f"{url}/api/corrections",
                           json={"point": i, "x": float(true_xy[i, 0]),
                                 "y": float(true_xy[i, 1]), "base_version": version,
                                 "user": "benchmark"})
                r.raise_for_status()
                version = r.json()["version"]
            dt = time.perf_counter() - t0
            corrected = np.array(c.get(f"{url}/api/traverse").json()["corrected"]).reshape(-1, 2)
        anchors = {i: tuple(true_xy[i]) for i in locations}
        transl = translate_only(reported, anchors)
        others = np.setdiff1d(np.arange(len(reported)), locations)
        print(f"demo traverse: {len(reported)} points, {len(locations)} Navcam locations "
              f"corrected through the server in {dt:.2f} s ({dt / len(locations) * 1e3:.1f} ms "
              "each, round trip incl. durable commit)")
        print("distance to ground truth, metres, over the points that were not dragged:")
        for name, xy in (("reported (before)", reported), ("fabric stretch (after)", corrected),
                         ("translation only", transl)):
            print(f"  {name:<24} {stats(np.hypot(*(xy - true_xy)[others].T))}")
        at = np.hypot(*(corrected - true_xy)[locations].T)
        print(f"  at the dragged locations: max {at.max():.2e} m")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
