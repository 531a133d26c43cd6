"""Every ``/api/stream`` gets a keep-alive comment from the one poller timer
(``ROVERMAP_SSE_KEEPALIVE``), and a correction still arrives, once, between keep-alives."""

from __future__ import annotations

import json
from pathlib import Path

import httpx

from rovermap import corrections
from rovermap.project import Project
from tests.conftest import make_project, running_server


def test_keepalives_between_events(tmp_path: Path) -> None:
    data = tmp_path / "site"
    make_project(data, n=20).close()
    with running_server(data, env={"ROVERMAP_SSE_KEEPALIVE": "0.05"}) as url, \
            httpx.stream("GET", f"{url}/api/stream", timeout=10) as r:
        lines = r.iter_lines()
        pings = 0
        corrections_seen: list[dict] = []
        moved = False
        for line in lines:
            if line == ": keep-alive":
                pings += 1
                if pings == 2 and not moved:  # the stream is live: correct from elsewhere
                    v = httpx.get(f"{url}/api/traverse").json()["version"]
                    resp = httpx.post(f"{url}/api/corrections", json={
                        "point": 3, "x": 1.0, "y": 2.0, "base_version": v},
                        headers={"Origin": url})
                    assert resp.status_code == 200, resp.text
                    moved = True
            elif line.startswith("data:") and "event" in json.loads(line[5:]):
                corrections_seen.append(json.loads(line[5:]))
            if moved and corrections_seen and pings >= 4:
                break
    assert len(corrections_seen) == 1 and corrections_seen[0]["event"]["point"] == 3
    assert [e.point for e in corrections.events(Project(data))] == [3]
