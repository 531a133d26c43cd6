"""A team's load on the team server: logged-in editors correcting, SSE viewers watching.

For each backend (SQLite, then PostgreSQL in the same run): two `rovermap serve` processes on
one project; E editors (each logged in, its own session) each send one correction a second,
based on the newest version it knows (a 409 is retried at once with the version the server
names, as a person would after the refresh); V viewers hold `/api/stream` open, half on each
server.  The editors run in this process (httpx), the viewers in two others (raw sockets), so
that one side's event loop does not delay the other's clocks; each process's own event-loop
lag is printed beside the latencies (what the client adds to them).  Printed: corrections
acknowledged, conflicts, acknowledged ones missing from the log (must be 0), correction latency
p50/p99 (target p99 < 100 ms), SSE delivery latency p50/p99 from the start of the acknowledged
request to each viewer's receipt (target p99 < 250 ms), and the two backends' ratio.

    .venv/bin/python benchmarks/team.py [--editors 50] [--viewers 200] [--duration 30]
                                        [--quick] [--pg URL]

PostgreSQL: ``--pg URL`` or ``$ROVERMAP_TEST_PG`` (``.ci/run`` starts one); without it the
PostgreSQL half is skipped, saying so.

Third part, cold overlay plans: one fresh `rovermap serve` on a project with many Navcam
mosaics (default: ``benchmarks/overlay.py``'s synthetic 320 mosaics in 200 x 200 m, generated
once into /tmp/rovermap-overlay-bench and reused; ``--plans-project DIR``: e.g. a copy of the
demo site) answers ``GET /api/overlay`` for every map tile of ``benchmarks/overlay.py``'s view
sequence, each once, over 64 connections (target p99 < 200 ms, none over 1 s; issue 11
measured p99 1.58 s and 24 over 2 s); and, on another fresh server, 8 browsers of 8
connections each touring those tiles together (the same plans asked for at once are computed
once); and the 64-connection pass against `serve --workers 2` (what `rovermap serve` runs by
default on 2 cores; each worker has its own masks and plans).  Beside them, in the same run:
the cold pass over one connection on a fresh server (what one plan costs alone; the reference
of the ratios), the 64-connection pass with 64 plans
computed at once (``ROVERMAP_OVERLAY_PLANS_AT_ONCE=64``, the previous concurrency; the default
computes one at a time, overlay/plan.py), with the masks preloaded at server start (a
starting server waits up to 5 s for them before it accepts requests, then goes on loading in
the background; ``ROVERMAP_OVERLAY_PRELOAD=0`` turns it off: passes are run without it, with
it, and after the server has been up 3 s), the warm pass over 64, and,
in this process, the CPU time of the 137 cold plans against the straightforward reference
of tests/overlay/test_exact.py (same plans asserted; the compiled plan loop of
overlay/kernel.py, as a server uses it).  The target is judged on every pass with the
server's own settings; the "no preload" ones are comparisons.

    .venv/bin/python benchmarks/team.py --plans-only      # only the third part
    .venv/bin/python benchmarks/team.py --no-plans        # only the first two
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import importlib.util
import multiprocessing
import os
import random
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import uvloop

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.conftest import free_port, make_project, running_server  # noqa: E402

from rovermap import corrections  # noqa: E402
from rovermap.db import accounts  # noqa: E402
from rovermap.project import Project  # noqa: E402

PASSWORD = "benchmark password"


def cpu_seconds(pids: list[int]) -> float:
    """CPU time (user + system) the processes ``pids`` have used so far (Linux /proc)."""
    total = 0
    for pid in pids:
        with contextlib.suppress(OSError):
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])
    return total / os.sysconf("SC_CLK_TCK")


SERVER_PIDS: list[int] = []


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
        SERVER_PIDS[:] = [p.pid for p in procs]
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


CORRECTION = re.compile(rb"id: (\d+)\.[^\n]*\nevent: correction\n")
"""A correction message in the stream ("id: <version>.<...>\nevent: correction\ndata: ...")."""


async def loop_lag(out: list[float], stop: asyncio.Event, every: float = 0.005) -> None:
    """Record how late this process's event loop wakes from ``every``-second sleeps: the
    delay this client itself adds to whatever it measures."""
    while not stop.is_set():
        t = time.perf_counter()
        await asyncio.sleep(every)
        out.append(time.perf_counter() - t - every)


async def _watch(base: str, cookie: str, received: list[tuple[int, float]],
                 ready: asyncio.Event) -> None:
    """One viewer: ``GET /api/stream`` over a raw socket (a browser's EventSource is native
    code; httpx would make this process the bottleneck), each correction's receipt time."""
    host, port = base.removeprefix("http://").split(":")
    reader, writer = await asyncio.open_connection(host, int(port))
    writer.write(f"GET /api/stream HTTP/1.1\r\nHost: {host}:{port}\r\nCookie: {cookie}\r\n"
                 "Accept: text/event-stream\r\n\r\n".encode())
    head = await reader.readuntil(b"\r\n\r\n")
    if b" 200 " not in head.split(b"\r\n", 1)[0]:
        raise RuntimeError(f"stream refused: {head[:80]!r}")
    ready.set()
    buf = b""
    try:
        while chunk := await reader.read(65536):
            now = time.perf_counter()
            buf += chunk
            cut = buf.rfind(b"\n\n")  # a message never spans two chunks: one write each
            if cut >= 0:
                received.extend((int(m[1]), now) for m in CORRECTION.finditer(buf, 0, cut + 2))
                buf = buf[cut + 2:]
    finally:
        writer.close()


async def _viewers(jobs: list[tuple[str, str]], conn: Any) -> None:
    received: list[list[tuple[int, float]]] = [[] for _ in jobs]
    ready = [asyncio.Event() for _ in jobs]
    tasks = [asyncio.create_task(_watch(b, c, received[i], ready[i]))
             for i, (b, c) in enumerate(jobs)]
    await asyncio.wait_for(asyncio.gather(*(e.wait() for e in ready)), 120)
    lag: list[float] = []
    stop = asyncio.Event()
    lagger = asyncio.create_task(loop_lag(lag, stop))
    cpu0 = time.process_time()
    conn.send("ready")
    loop = asyncio.get_running_loop()
    acked: set[int] = await loop.run_in_executor(None, conn.recv)  # the editors are done
    cpu = time.process_time() - cpu0
    stop.set()
    until = time.perf_counter() + 15  # the last events reach the viewers (a loaded machine)
    while time.perf_counter() < until and any(
            sum(1 for i, _ in r if i in acked) < len(acked) for r in received):
        await asyncio.sleep(0.2)
    for t in tasks:
        t.cancel()
    await asyncio.gather(*tasks, lagger, return_exceptions=True)
    conn.send(([x for r in received for x in r], lag, cpu))


def viewer_process(jobs: list[tuple[str, str]], conn: Any) -> None:
    """A process holding the streams ``jobs`` ((server, session cookie) each) open."""
    uvloop.run(_viewers(jobs, conn))


async def run(urls: list[str], editors: int, viewers: int, duration: float) -> dict[str, object]:
    """Editors in this process (httpx, one client each); viewers in two other processes
    (:func:`viewer_process`), so that neither side's event loop delays the other's clocks.
    Times are ``time.perf_counter()``, CLOCK_MONOTONIC on Linux: one clock for all processes."""
    sent: dict[int, float] = {}       # event id -> start of the request that made it
    acked: dict[int, tuple[int, float, float]] = {}  # event id -> (point, x, y)
    lat: list[float] = []
    conflicts = 0
    start = asyncio.Event()
    stop = asyncio.Event()
    limits = httpx.Limits(max_connections=editors + 10)

    async def login(c: httpx.AsyncClient, name: str) -> None:
        r = await c.post("/api/login", json={"name": name, "password": PASSWORD})
        r.raise_for_status()

    cookies: dict[str, str] = {}
    for base in urls:  # one viewer session per server, shared by its viewers' streams
        async with httpx.AsyncClient(base_url=base, headers={"Origin": base}, timeout=60) as c:
            await login(c, "viewer")
            cookies[base] = "; ".join(f"{k}={v}" for k, v in c.cookies.items())
    ctx = multiprocessing.get_context("spawn")
    jobs = [(urls[i % len(urls)], cookies[urls[i % len(urls)]]) for i in range(viewers)]
    procs, pipes = [], []
    for part in (jobs[0::2], jobs[1::2]):
        mine, theirs = ctx.Pipe()
        procs.append(ctx.Process(target=viewer_process, args=(part, theirs), daemon=True))
        procs[-1].start()
        pipes.append(mine)
    loop = asyncio.get_running_loop()
    for pipe in pipes:
        if await loop.run_in_executor(None, pipe.recv) != "ready":
            raise RuntimeError("a viewer process failed")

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

    eready = [asyncio.Event() for _ in range(editors)]
    etasks = [asyncio.create_task(editor(k, eready[k])) for k in range(editors)]
    await asyncio.wait_for(asyncio.gather(*(e.wait() for e in eready)), 300)
    lag: list[float] = []
    lagger = asyncio.create_task(loop_lag(lag, stop))
    start.set()
    cpu0, own0 = cpu_seconds(SERVER_PIDS), time.process_time()
    await asyncio.sleep(duration)
    stop.set()
    cpu1, own1 = cpu_seconds(SERVER_PIDS), time.process_time()
    await asyncio.gather(*etasks, lagger)
    received: list[tuple[int, float]] = []
    viewer_lag: list[float] = []
    viewer_cpu = 0.0
    for pipe in pipes:
        pipe.send(set(sent))
    for pipe, proc in zip(pipes, procs, strict=True):
        got, vlag, vcpu = await loop.run_in_executor(None, pipe.recv)
        received += got
        viewer_lag += vlag
        viewer_cpu += vcpu
        proc.join(30)
    deliveries = [t - sent[i] for i, t in received if i in sent]
    per_event = {i: 0 for i in sent}
    for i, _ in received:
        if i in per_event:
            per_event[i] += 1
    dup = sum(1 for n in per_event.values() if n > viewers)
    if dup:
        print(f"  {dup} events delivered more than once to some viewer", flush=True)
    return {"acked": acked, "lat": lat, "conflicts": conflicts, "deliveries": deliveries,
            "server_cpu": cpu1 - cpu0, "client_cpu": own1 - own0, "duration": duration,
            "viewer_cpu": viewer_cpu, "editor_lag": lag, "viewer_lag": viewer_lag}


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
            res = uvloop.run(run(urls, args.editors, args.viewers, args.duration))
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
    dur, scpu, ccpu = (float(res[k]) for k in  # type: ignore[arg-type]
                       ("duration", "server_cpu", "client_cpu"))
    per = scpu / max(len(acked), 1) * 1000
    vcpu = float(res["viewer_cpu"])  # type: ignore[arg-type]
    elag: list[float] = res["editor_lag"]  # type: ignore[assignment]
    vlag: list[float] = res["viewer_lag"]  # type: ignore[assignment]
    print(f"{'':<10} CPU: servers {scpu / dur:.0%} of a core ({per:.1f}"
          f" ms per acknowledged correction, its SSE fan-out included), editors' client "
          f"{ccpu / dur:.0%}, viewers' 2 clients {vcpu / dur:.0%}; client event-loop lag p99: "
          f"editors {pct(elag, 99):.1f} ms, viewers {pct(vlag, 99):.1f} ms; load "
          f"{os.getloadavg()[0]:.1f}", flush=True)
    return out


# -- cold overlay plans ------------------------------------------------------------------------
PLANS_TARGET_P99_MS = 200.0
PLANS_LIMIT_S = 1.0


def _overlay_bench() -> Any:
    """``benchmarks/overlay.py`` as a module (its synthetic area and view sequence)."""
    spec = importlib.util.spec_from_file_location("overlay_bench", ROOT / "benchmarks"
                                                  / "overlay.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["overlay_bench"] = mod  # its dataclasses and worker processes need the name
    spec.loader.exec_module(mod)
    return mod


def plan_tiles(ob: Any, project: Project) -> list[tuple[int, int, int]]:
    """Every map tile of the overlay benchmark's view sequence, each once, in view order."""
    trav = project.traverse()
    assert trav is not None
    pos = {int(r["point"]): (float(trav.xy[r["point"], 0]), float(trav.xy[r["point"], 1]))
           for r in project.mosaics()}
    out: dict[tuple[int, int, int], None] = {}
    for kind, v in ob.views_for(False, ob.view_centre(pos)):
        if kind == "view":
            for i in range(v.n):
                for j in range(v.n):
                    out[(v.z, v.x0 + i, v.y0 + j)] = None
    return list(out)


async def _get(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, host: str,
               path: str) -> int:
    """One keep-alive ``GET`` on an open connection; its status.  A minimal HTTP/1.1 client:
    httpx costs the one client process more than the server's warm plans do."""
    writer.write(f"GET {path} HTTP/1.1\r\nHost: {host}\r\n\r\n".encode())
    head = await reader.readuntil(b"\r\n\r\n")
    status = int(head.split(b" ", 2)[1])
    length = next(int(line.split(b":", 1)[1]) for line in head.split(b"\r\n")
                  if line.lower().startswith(b"content-length:"))
    await reader.readexactly(length)
    return status


def server_processes(url: str) -> list[int]:
    """The processes of the ``rovermap serve`` at ``url`` that answer requests: its workers
    (``--workers N``), else itself."""
    import psutil

    port = url.rsplit(":", 1)[1]
    for proc in psutil.process_iter(["cmdline"]):
        cmd = proc.info["cmdline"] or []
        if "serve" in cmd and "--port" in cmd and cmd[cmd.index("--port") + 1:][:1] == [port]:
            kids = [k.pid for k in proc.children() if "spawn_main" in " ".join(k.cmdline())]
            return kids or [proc.pid]
    raise RuntimeError(f"no rovermap serve process on port {port}")


async def plan_pass(url: str, tiles: list[tuple[int, int, int]], conns: int,
                    users: int = 1) -> list[float]:
    """Ask for the plans of ``tiles`` over ``conns`` connections; the latency of each.

    ``users`` > 1: that many browsers at once, ``conns // users`` connections each, every one
    touring the same tiles in the same order (a team opening the site together).
    """
    lat: list[float] = []
    per_user = max(1, conns // users)
    host = url.split("//", 1)[1]
    name, port = host.rsplit(":", 1)

    async def worker(queue: asyncio.Queue[tuple[int, int, int]]) -> None:
        reader, writer = await asyncio.open_connection(name, int(port))
        try:
            while not queue.empty():
                z, x, y = queue.get_nowait()
                t0 = time.perf_counter()
                status = await _get(reader, writer, host, f"/api/overlay?z={z}&x={x}&y={y}")
                lat.append(time.perf_counter() - t0)
                if status != 200:
                    raise RuntimeError(f"/api/overlay?z={z}&x={x}&y={y}: HTTP {status}")
        finally:
            writer.close()

    jobs = []
    for _ in range(users):
        queue: asyncio.Queue[tuple[int, int, int]] = asyncio.Queue()
        for t in tiles:
            queue.put_nowait(t)
        jobs += [worker(queue) for _ in range(per_user)]
    await asyncio.gather(*jobs)
    return lat


def cold_plans(args: argparse.Namespace) -> bool:
    ob = _overlay_bench()
    if args.plans_project:
        root = Path(args.plans_project)
        src = f"project {root}"
    else:
        root = Path("/tmp/rovermap-overlay-bench/brief-320-4cm-webp-spirit")
        ob.generate(root, 320, 0.04, "webp", "brief", 7, os.cpu_count() or 2, "spirit").close()
        src = "synthetic: 320 mosaics in 200 x 200 m (benchmarks/overlay.py)"
    p = Project(root, create=False)
    tiles = plan_tiles(ob, p)
    n_mosaics = len(p.mosaics())
    p.close()
    print(f"cold overlay plans: {src}, {n_mosaics} mosaics, {len(tiles)} map tiles of the "
          f"overlay benchmark's views, load {os.getloadavg()[0]:.1f}", flush=True)
    cpu_ref, cpu_new = in_process(root, tiles)
    print(f"  in process, one thread, cold (masks read from disk): {cpu_new:.3f} s CPU for the "
          f"{len(tiles)} plans; the straightforward reference (tests/overlay/test_exact.py) "
          f"{cpu_ref:.3f} s: {cpu_ref / cpu_new:.1f}x; load {os.getloadavg()[0]:.1f}", flush=True)
    off = {"ROVERMAP_DB": "sqlite", "ROVERMAP_OVERLAY_PRELOAD": "0"}
    on = {"ROVERMAP_DB": "sqlite"}
    conns = args.plan_connections
    rows: list[tuple[str, list[float]]] = []
    splits: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory(prefix="rovermap-plans-") as tmp:
        def fresh(label: str, env: dict[str, str], users: int = 1, n: int = conns,
                  wait: float = 0.0, warm: bool = False, workers: int = 1) -> None:
            with running_server(root, env=env, log=Path(tmp) / "s.log",
                                workers=workers) as url:
                time.sleep(wait)
                procs = server_processes(url)
                before = [cpu_seconds([q]) for q in procs]
                rows.append((label, uvloop.run(plan_pass(url, tiles, n, users))))
                if workers > 1:  # how the pass's work split between the workers
                    splits[label] = [cpu_seconds([q]) - b for q, b in zip(procs, before,
                                                                          strict=True)]
                if warm:
                    rows.append((f"warm, {n} connections", uvloop.run(plan_pass(url, tiles,
                                                                                   n))))
        # rows with settings other than the server's defaults are comparisons, not judged
        fresh("cold, 1 connection (reference)", off, n=1)
        fresh(f"cold, {conns} conns, 64 at once, no preload", off | {
            "ROVERMAP_OVERLAY_PLANS_AT_ONCE": "64"})
        fresh(f"cold, {conns} conns, no preload", off)
        fresh(f"cold, {conns} conns, fresh server", on)
        fresh(f"cold, {conns} conns, after 3 s up", on, wait=3.0, warm=True)
        fresh(f"cold, 8 browsers x {conns // 8}, no preload", off, users=8)
        fresh(f"cold, 8 browsers x {conns // 8}, 3 s up", on, users=8, wait=3.0)
        # the team deployment of the first part: two server processes (here `serve --workers
        # 2`, one socket), each with its own masks and plans
        fresh(f"cold, {conns} conns, 2 workers", on, workers=2)
        fresh(f"cold, {conns} conns, 2 workers, 3 s up", on, wait=3.0, workers=2)
    serial = rows[0][1]
    for label, lat in rows:
        over = sum(1 for v in lat if v > PLANS_LIMIT_S)
        split = splits.get(label)
        print(f"  {label:<34} p50 {pct(lat, 50):7.1f} ms  p99 {pct(lat, 99):7.1f} ms  max "
              f"{max(lat) * 1000:7.1f} ms  mean {sum(lat) / len(lat) * 1000:7.1f} ms  over 1 s "
              f"{over:>3}" + ("" if split is None else "  CPU per worker "
                              + " / ".join(f"{c:.2f}" for c in split) + " s"), flush=True)
    ok = True
    for label, lat in rows[1:]:
        if label.startswith("warm"):
            continue
        good = pct(lat, 99) < PLANS_TARGET_P99_MS and max(lat) <= PLANS_LIMIT_S
        judged = "no preload" not in label
        ok &= good or not judged
        verdict = ("OK" if good else "MISSES TARGET") if judged else (
            f"{'within' if good else 'beyond'} it; a comparison (not the server's defaults)")
        print(f"  {label}: p99 {pct(lat, 99) / pct(serial, 99):.1f}x the one-connection pass's"
              f" (target p99 < {PLANS_TARGET_P99_MS:.0f} ms, none over {PLANS_LIMIT_S:.0f} s): "
              f"{verdict}", flush=True)
    print(f"  cold plans under {conns} connections, every row with the server's defaults: "
          f"{'TARGET MET' if ok else 'TARGET MISSED'}", flush=True)
    each = sum(serial) / len(serial) * 1000
    print(f"  cold pass work: {sum(serial):.2f} s of plans alone ({each:.1f} ms each); preload: "
          f"masks loaded in a background thread at server start (ROVERMAP_OVERLAY_PRELOAD=0 "
          f"turns it off); load {os.getloadavg()[0]:.1f}", flush=True)
    return ok


def in_process(root: Path, tiles: list[tuple[int, int, int]]) -> tuple[float, float]:
    """CPU seconds of the benchmark's plans in this process, each on a fresh overlay (masks
    read from disk): the straightforward reference of tests/overlay/test_exact.py (whole
    map-tile arrays, scipy erosion, ``np.load``), then ``Overlay.plan``; the plans must be
    identical."""
    from tests.overlay.test_exact import reference_plan

    from rovermap.overlay.cache import MASKS_NAME
    from rovermap.overlay.plan import Overlay, warm_kernel

    warm_kernel()  # the compiled plan loop (overlay/kernel.py), as a server's preload makes it

    p = Project(root, create=False)
    trav = p.traverse()
    assert trav is not None
    ov = Overlay(Path(p.tiles_dir))
    ov.sync(p, trav.xy)
    loaded: dict[Path, Any] = {}

    def tile(m: Any, z: int, x: int, y: int) -> tuple[np.ndarray, np.ndarray] | None:
        f = loaded.get(m.pyramid_dir)
        if f is None:
            with np.load(m.pyramid_dir / MASKS_NAME) as npz:
                ne = npz["nonempty"].tolist()
                before = np.cumsum(ne) - np.array(ne, int)  # non-empty tiles before each
                f = loaded[m.pyramid_dir] = (
                    {(t[0], t[1], t[2]): (int(k) if e else -1) for t, e, k in zip(
                        npz["tiles"].tolist(), ne, before.tolist(), strict=True)},
                    npz["may"], npz["sure"], npz["sure_row"], int(npz["tile_size"]))
        rows, may, sure, sure_row, n = f
        i = rows.get((z, x, y), -1)
        if i < 0:
            return None
        a = np.unpackbits(may[i], count=n * n).reshape(n, n).astype(bool)
        j = int(sure_row[i])
        return a, (a if j < 0 else np.unpackbits(sure[j], count=n * n).reshape(n, n)
                   .astype(bool))

    grid = ov.grid
    c0 = time.process_time()
    ref = [reference_plan(ov.index, tile, grid.tile_bounds(*t), grid.resolution(t[0]),
                          ov.erosion, grid.tile_size) for t in tiles]
    c1 = time.process_time()
    ov = Overlay(Path(p.tiles_dir))
    ov.sync(p, trav.xy)
    c2 = time.process_time()
    new = [ov.plan(*t)[0] for t in tiles]
    c3 = time.process_time()
    assert [list(map(tuple, r)) for r in ref] == [list(map(tuple, r)) for r in new], \
        "the plans differ from the reference"
    p.close()
    return c1 - c0, c3 - c2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--editors", type=int, default=50)
    ap.add_argument("--viewers", type=int, default=200)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--quick", action="store_true", help="10 editors, 40 viewers, 8 s")
    ap.add_argument("--pg", default=os.environ.get("ROVERMAP_TEST_PG"))
    ap.add_argument("--plans-project", help="cold plans on this project (default: synthetic)")
    ap.add_argument("--plan-connections", type=int, default=64)
    ap.add_argument("--plans-only", action="store_true", help="only the cold overlay plans")
    ap.add_argument("--no-plans", action="store_true", help="skip the cold overlay plans")
    args = ap.parse_args()
    if args.quick:
        args.editors, args.viewers, args.duration = 10, 40, 8.0
    if not args.plans_only:
        team(args)
    if not args.no_plans:
        cold_plans(args)


def team(args: argparse.Namespace) -> None:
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
          f"{pg['sse_p99'] / sq['sse_p99']:.2f}x, acked {pg['acked'] / max(sq['acked'], 1):.2f}x"
          f", load {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
