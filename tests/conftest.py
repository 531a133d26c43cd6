"""Fixtures shared by the whole suite: small projects, a real server in a subprocess."""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Coroutine, Iterator
from pathlib import Path
from typing import Any, TypeVar

import httpx
import numpy as np
import pytest

from rovermap.body import SiteFrame
from rovermap.models import Traverse
from rovermap.project import Project

SHARED = Path(os.environ.get("ROVERMAP_SHARED")
              or Path(__file__).resolve().parents[2] / "shared")
"""The workspace's shared/ folder (../shared from the project root; ROVERMAP_SHARED overrides)."""
REALDATA = SHARED / "realdata"


T = TypeVar("T")


def run_async(coro: Coroutine[Any, Any, T]) -> T:
    """``asyncio.run(coro)`` in a thread of its own: the browser tests' Playwright session keeps
    an event loop running in the main thread, where ``asyncio.run`` refuses to start."""
    out: dict[str, Any] = {}

    def target() -> None:
        try:
            out["value"] = asyncio.run(coro)
        except BaseException as exc:  # re-raised in the caller's thread
            out["error"] = exc

    t = threading.Thread(target=target)
    t.start()
    t.join()
    if "error" in out:
        raise out["error"]
    return out["value"]  # type: ignore[no-any-return]


def realdata(rel: str | Path) -> Path:
    """A file of ../shared/realdata (relative, or a path inside it), or skip the test.

    The one place that decides: real data is the only thing a test may skip for, because a
    clone outside the workspace has no ../shared (shared/README.md).
    """
    p = REALDATA / rel
    if not p.exists():
        pytest.skip(f"real data {p} is not here (a clone outside the workspace has no ../shared)")
    return p


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def running_server(data: Path, *, port: int | None = None, workers: int = 1,
                   env: dict[str, str] | None = None, log: Path | None = None) -> Iterator[str]:
    """Start ``rovermap serve`` on ``data`` in a subprocess; yield its base URL.

    The server's output goes to ``log`` (default: ``server.log`` beside ``data``) and is shown
    when it fails to start.
    """
    port = port or free_port()
    log = log or Path(data).parent / "server.log"
    cmd = [sys.executable, "-m", "rovermap", "--data", str(data), "serve", "--port", str(port),
           "--workers", str(workers)]
    with open(log, "w") as out:
        proc = subprocess.Popen(cmd, env={**os.environ, **(env or {})}, stdout=out,
                                stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"server exited with {proc.returncode}:\n{log.read_text()}")
            try:
                if httpx.get(f"{url}/api/me", timeout=1).status_code == 200:  # public
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError(f"server did not start within 30 s:\n{log.read_text()}")
            time.sleep(0.1)
        yield url
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def make_project(root: Path, n: int = 200, seed: int = 0) -> Project:
    """A small project: a site at Meridiani, a wiggly reported traverse, Navcam every 10."""
    rng = np.random.default_rng(seed)
    p = Project(root)
    p.set_site(SiteFrame.from_reference(-1.9462, 354.4734), name="Test site")
    steps = rng.normal(0.0, 0.2, (n, 2)) + np.array([1.0, 0.3])
    xy = np.cumsum(steps, axis=0) - steps[0]
    pairs = np.where(np.arange(n) % 10 == 9, 4, 0)
    p.set_traverse(Traverse.from_xy(xy, sol=np.arange(n) // 20 + 1, site=np.arange(n) // 50 + 1,
                                    drive=np.arange(n) % 50, pairs=pairs))
    return p


@pytest.fixture
def project(tmp_path: Path) -> Project:
    return make_project(tmp_path / "site")
