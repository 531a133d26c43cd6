"""A team's load on the team server: logged-in editors correcting, SSE viewers watching.

For each backend (SQLite, then PostgreSQL in the same run): two `rovermap serve` processes on
one project; E editors (each logged in, its own session) each send one correction a second,
based on the newest version it knows (a 409 is retried at once with the version the server
names, as a person would after the refresh); V viewers hold `/api/stream` open, half on each
server.  Printed: corrections acknowledged, conflicts, acknowledged ones missing from the log
(must be 0), correction latency p50/p99 (target p99 < 100 ms), SSE delivery latency p50/p99
from the start of the acknowledged request to each viewer's receipt (target p99 < 250 ms),
and the two backends' ratio.

    .venv/bin/python benchmarks/team.py [--editors 50] [--viewers 200] [--duration 30]
                                        [--quick] [--pg URL]

PostgreSQL: ``--pg URL`` or ``$ROVERMAP_TEST_PG`` (``.ci/run`` starts one); without it the
PostgreSQL half is skipped, saying so.  Cold overlay plans (issue 11, 64 connections) need a
project with Navcam mosaics and are measured by ``benchmarks/overlay.py``, not here.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.conftest import free_port, make_project  # noqa: E402

from rovermap import corrections  # noqa: E402
from rovermap.db import accounts  # noqa: E402
from rovermap.project import Project  # noqa: E402

PASSWORD = "benchmark password"


@contextlib.contextmanager
def servers(root: Path, n: int, db: str | None) -> Iterator[list[str]]:
    procs, urls = [], []
    env = {k: v for k, v in os.environ.items() if k != "ROVERMAP_DB"}
    if db:
        env["ROVERMAP_DB"] = db
    try:
        for _ in range(n):
            port = free_port()
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "rovermap", "--data", str(root), "serve", "--port",
                 str(port), "--workers", "1"], env=env, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL))
            urls.append(f"http://127.0.0.1:{port}")
        deadline = time.monotonic() + 60
        for u in urls:
            while True:
                with contextlib.suppress(httpx.HTTPError):
                    if httpx.get(f"{u}/api/me", timeout=1).status_code == 200:
                        break
                if time.monotonic() > deadline:
                    raise RuntimeError(f"server {u} did not start")
                time.sleep(0.1)
        yield urls
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def pct(a: list[float], q: float) -> float:
    return float(np.percentile(np.array(a) * 1000, q)) if a else float("nan")


async def run(urls: list[str], editors: int, viewers: int, duration: float) -> dict[str, object]:
    sent: dict[int, float] = {}       # event id -> start of the request that made it
    acked: dict[int, tuple[int, float, float]] = {}  # event id -> (point, x, y)
    lat: list[float] = []
    conflicts = 0
    received: list[tuple[int, float]] = []  # (event id, when a viewer got it)
    start = asyncio.Event()
    stop = asyncio.Event()
    limits = httpx.Limits(max_connections=viewers + editors + 10)

    async def login(c: httpx.AsyncClient, name: str) -> None:
        r = await c.post("/api/login", json={"name": name, "password": PASSWORD})
        r.raise_for_status()

    sessions: dict[str, httpx.Cookies] = {}
    for base in urls:  # one viewer session per server, shared by its viewers' streams
        async with httpx.AsyncClient(base_url=base, headers={"Origin": base}) as c:
            await login(c, "viewer")
            sessions[base] = c.cookies

    async def viewer(i: int, ready: asyncio.Event) -> None:
        base = urls[i % len(urls)]
        async with httpx.AsyncClient(base_url=base, headers={"Origin": base}, timeout=None,
                                     limits=limits, cookies=sessions[base]) as c, \
                c.stream("GET", "/api/stream") as r:
            ready.set()
            async for line in r.aiter_lines():
                if line.startswith("data:"):
                    d = json.loads(line[5:])
                    ev = d.get("event")
                    if ev:
                        received.append((ev["id"], time.perf_counter()))

    async def editor(k: int, ready: asyncio.Event) -> None:
        nonlocal conflicts
        base = urls[k % len(urls)]
        rng = random.Random(k)
        async with httpx.AsyncClient(base_url=base, headers={"Origin": base}, timeout=30,
                                     limits=limits) as c:
            await login(c, f"editor{k}")  # before the clock starts (argon2 is slow on purpose)
            ready.set()
            await start.wait()
            version = (await c.get("/api/traverse")).json()["version"]
            await asyncio.sleep(rng.random())
            while not stop.is_set():
                t_next = time.perf_counter() + 1.0
                point = rng.randrange(200)
                x, y = rng.uniform(-50, 50), rng.uniform(-50, 50)
                for _ in range(100):
                    t0 = time.perf_counter()
                    r = await c.post("/api/corrections", json={
                        "point": point, "x": x, "y": y, "base_version": version})
                    dt = time.perf_counter() - t0
                    if r.status_code == 409:
                        conflicts += 1
                        version = r.json()["current_version"]
                        continue
                    r.raise_for_status()
                    lat.append(dt)
                    version = r.json()["version"]
                    sent[version] = t0
                    acked[version] = (point, x, y)
                    break
                await asyncio.sleep(max(0.0, t_next - time.perf_counter()))

    ready = [asyncio.Event() for _ in range(viewers)]
    vtasks = [asyncio.create_task(viewer(i, ready[i])) for i in range(viewers)]
    await asyncio.wait_for(asyncio.gather(*(e.wait() for e in ready)), 120)
    eready = [asyncio.Event() for _ in range(editors)]
    etasks = [asyncio.create_task(editor(k, eready[k])) for k in range(editors)]
    await asyncio.wait_for(asyncio.gather(*(e.wait() for e in eready)), 300)
    start.set()
    await asyncio.sleep(duration)
    stop.set()
    await asyncio.gather(*etasks)
    until = time.perf_counter() + 15  # the last events reach the viewers (a loaded machine)
    while time.perf_counter() < until and \
            sum(1 for i, _ in received if i in sent) < len(sent) * viewers:
        await asyncio.sleep(0.2)
    for t in vtasks:
        t.cancel()
    await asyncio.gather(*vtasks, return_exceptions=True)
    deliveries = [t - sent[i] for i, t in received if i in sent]
    per_event = {i: 0 for i in sent}
    for i, _ in received:
        if i in per_event:
            per_event[i] += 1
    dup = sum(1 for n in per_event.values() if n > viewers)
    if dup:
        print(f"  {dup} events delivered more than once to some viewer", flush=True)
    return {"acked": acked, "lat": lat, "conflicts": conflicts, "deliveries": deliveries}


def one_backend(label: str, db: str | None, args: argparse.Namespace) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="rovermap-team-") as tmp:
        root = Path(tmp) / "site"
        old = os.environ.pop("ROVERMAP_DB", None)
        if db:
            os.environ["ROVERMAP_DB"] = db
        try:
            p = make_project(root)
            for k in range(args.editors):
                accounts.add_user(p, f"editor{k}", "editor", PASSWORD)
            accounts.add_user(p, "viewer", "viewer", PASSWORD)
            p.close()
        finally:
            os.environ.pop("ROVERMAP_DB", None)
            if old is not None:
                os.environ["ROVERMAP_DB"] = old
        with servers(root, 2, db) as urls:
            res = asyncio.run(run(urls, args.editors, args.viewers, args.duration))
        log = {e.id: e for e in corrections.events(Project(root, db=db or "sqlite"))}
    acked: dict[int, tuple[int, float, float]] = res["acked"]  # type: ignore[assignment]
    lost = [i for i, (pt, x, y) in acked.items()
            if i not in log or log[i].point != pt or log[i].to_xy != (x, y)]
    lat: list[float] = res["lat"]  # type: ignore[assignment]
    dl: list[float] = res["deliveries"]  # type: ignore[assignment]
    expected = len(acked) * args.viewers
    out = {"acked": len(acked), "conflicts": float(res["conflicts"]),  # type: ignore[arg-type]
           "lost": len(lost), "p50": pct(lat, 50), "p99": pct(lat, 99),
           "sse_p50": pct(dl, 50), "sse_p99": pct(dl, 99),
           "delivered": len(dl) / expected if expected else float("nan")}
    ok = out["lost"] == 0 and out["p99"] < 100 and out["sse_p99"] < 250
    print(f"{label:<10} acked {out['acked']:>5}  409s {out['conflicts']:>5.0f}  lost "
          f"{out['lost']}  correction p50 {out['p50']:6.1f} ms p99 {out['p99']:6.1f} ms  "
          f"SSE p50 {out['sse_p50']:6.1f} ms p99 {out['sse_p99']:6.1f} ms  delivered "
          f"{out['delivered']:.1%}  {'OK' if ok else 'MISSES TARGET'}", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--editors", type=int, default=50)
    ap.add_argument("--viewers", type=int, default=200)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--quick", action="store_true", help="10 editors, 40 viewers, 8 s")
    ap.add_argument("--pg", default=os.environ.get("ROVERMAP_TEST_PG"))
    args = ap.parse_args()
    if args.quick:
        args.editors, args.viewers, args.duration = 10, 40, 8.0
    print(f"team load: {args.editors} editors x 1 correction/s, {args.viewers} SSE viewers, "
          f"{args.duration:.0f} s, 2 server processes, cores {os.cpu_count()}, load "
          f"{os.getloadavg()[0]:.1f}", flush=True)
    sq = one_backend("sqlite", None, args)
    if not args.pg:
        print("postgresql skipped: no --pg URL and ROVERMAP_TEST_PG unset")
        return
    from tests.pgtest import pg_url

    os.environ["ROVERMAP_TEST_PG"] = args.pg
    with pg_url() as url:
        pg = one_backend("postgresql", url, args)
    print(f"postgresql / sqlite: correction p99 {pg['p99'] / sq['p99']:.2f}x, SSE p99 "
          f"{pg['sse_p99'] / sq['sse_p99']:.2f}x, acked {pg['acked'] / max(sq['acked'], 1):.2f}x")


if __name__ == "__main__":
    main()
