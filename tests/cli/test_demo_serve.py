"""`rovermap demo` serves the map before the Navcam mosaics are built (a first map in a minute):
the mosaics come from a background build while the server runs, which stops with it."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import httpx
import pytest
from tests.conftest import free_port

pytestmark = pytest.mark.slow


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True,
                         text=True).stdout
    return [int(p) for p in out.split()]


def test_serves_first_then_adds_mosaics(tmp_path):
    data, port = tmp_path / "d", free_port()
    log = tmp_path / "demo.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "rovermap", "--data", str(data), "demo",
                                 "--size", "512", "--port", str(port)], stdout=out,
                                stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 240
        site = None
        while site is None:
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            try:
                r = httpx.get(f"{url}/api/site", timeout=2)
                site = r.json() if r.status_code == 200 else None
            except httpx.HTTPError:
                time.sleep(0.2)
        # served before any mosaic is built; the page and the basemap are there
        assert httpx.get(url + "/").status_code == 200
        assert [lay["kind"] for lay in httpx.get(f"{url}/api/layers").json()]
        assert "being added while the map is open" in log.read_text()
        assert _children(proc.pid), "no background build"
        while not httpx.get(f"{url}/api/mosaics").json():
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(1)
        v = httpx.get(f"{url}/api/site").json()["mosaics_version"]
        assert v > site["mosaics_version"]
    finally:
        kids = _children(proc.pid)
        proc.send_signal(signal.SIGTERM)
        proc.wait(90)
    # the background build and its worker processes (its process group) stop with the server
    deadline = time.monotonic() + 90
    while left := _in_groups(kids):
        assert time.monotonic() < deadline, f"background build still running: {left}"
        time.sleep(0.5)


def _in_groups(groups: list[int]) -> list[str]:
    """Live (not zombie) processes whose process group is one of ``groups``."""
    out = subprocess.run(["ps", "-eo", "pid=,pgid=,stat="], capture_output=True,
                         text=True).stdout
    rows = [line.split() for line in out.splitlines()]
    return [r[0] for r in rows if len(r) == 3 and int(r[1]) in groups and r[2][0] != "Z"]
