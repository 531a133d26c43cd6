"""The proposals API, through a real server."""

from __future__ import annotations

import time

import httpx
import numpy as np
import pytest

from tests.conftest import running_server

from .conftest import Site


def _write(url: str, path: str, body: object) -> httpx.Response:
    return httpx.post(f"{url}{path}", json=body, headers={"Origin": url}, timeout=60)


@pytest.mark.slow
def test_suggest_accept_reject(fresh_site: Site) -> None:
    with running_server(fresh_site.root) as url:
        assert httpx.get(f"{url}/api/proposals").json()["proposals"] == []
        r = _write(url, "/api/locations/2/suggest", {})
        assert r.status_code == 200, r.text
        prop = r.json()
        assert prop["confident"] and prop["status"] == "open"
        assert np.hypot(prop["x"] - fresh_site.true_xy[2, 0],
                        prop["y"] - fresh_site.true_xy[2, 1]) < 0.1
        assert prop["from"] == list(fresh_site.reported_xy[2])
        # a write from another page is refused, as every write
        bad = httpx.post(f"{url}/api/proposals/2/accept", json={"base_version": 0},
                         headers={"Origin": "http://evil.example"})
        assert bad.status_code == 403
        r = _write(url, "/api/proposals/2/accept", {"base_version": 5})
        assert r.status_code == 409  # stale version
        r = _write(url, "/api/proposals/2/accept", {"base_version": 0})
        assert r.status_code == 200, r.text
        ev = r.json()["event"]
        assert ev["auto"] and ev["kind"] == "move" and ev["heading_deg"] is not None
        tr = httpx.get(f"{url}/api/traverse").json()
        assert tr["version"] == 1
        r = _write(url, "/api/proposals/2/reject", {})
        assert r.status_code == 400  # already accepted
        assert _write(url, "/api/locations/3/suggest", {}).status_code == 404  # no mosaic
        assert _write(url, "/api/locations/1/suggest", {"x": 1}).status_code == 400
        # suggest all in the background; the list fills in
        r = _write(url, "/api/proposals/suggest-all", {})
        assert r.status_code == 202, r.text
        deadline = time.monotonic() + 60
        while True:
            got = httpx.get(f"{url}/api/proposals").json()
            if not got["batch"]["running"]:
                break
            assert time.monotonic() < deadline
            time.sleep(0.3)
        assert got["batch"]["done"] == 3
        by = {p["point"]: p for p in got["proposals"]}
        assert sorted(by) == [1, 2, 4] and not by[4]["confident"]
        r = _write(url, "/api/proposals/4/reject", {})
        assert r.status_code == 200
        assert [p["point"] for p in httpx.get(
            f"{url}/api/proposals?status=rejected").json()["proposals"]] == [4]
