"""The server, run for real (uvicorn in a subprocess) and spoken to over HTTP."""

from __future__ import annotations

import getpass
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from rovermap import corrections
from rovermap.fabric import stretch
from rovermap.project import Project
from tests.conftest import free_port, make_project, running_server
from tests.pgtest import BACKENDS, backend_env


@pytest.fixture(scope="module")
def site_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("served") / "site"
    p = make_project(root)
    tile = root / "tiles" / "base" / "0" / "0"
    tile.mkdir(parents=True)
    (tile / "0.webp").write_bytes(b"RIFF\x00\x00\x00\x00WEBP-test-tile")
    (root / "secret.txt").write_text("not for the web")
    p.add_layer("base", "Base", "image",
                {"kind": "image", "format": "webp", "ext": "webp", "tile_size": 256,
                 "width": 256, "height": 256, "max_zoom": 0, "resolution": 1.0,
                 "extent": [-128.0, -128.0, 128.0, 128.0], "path": "{z}/{x}/{y}.webp"})
    p.close()
    return root


def write(method: str, target: str, **kwargs) -> httpx.Response:
    """A write as the page sends it: JSON, with the server's own Origin."""
    origin = "/".join(target.split("/")[:3])
    headers = {"Origin": origin, **kwargs.pop("headers", {})}
    return httpx.request(method, target, headers=headers, **kwargs)


@pytest.fixture(scope="module")
def url(site_dir):
    with running_server(site_dir) as u:
        yield u


def test_listens_on_loopback_and_serves_site(url):
    assert url.startswith("http://127.0.0.1:")
    site = httpx.get(f"{url}/api/site").json()
    assert site["name"] == "Test site"
    assert site["frame"]["eqc"]["radius_m"] == 3396190.0
    assert site["extent"] == [-128.0, -128.0, 128.0, 128.0]
    layers = httpx.get(f"{url}/api/layers").json()
    assert layers[0]["tile_url"] == "/tiles/base/0/{z}/{x}/{y}.webp"  # 0: a pre-build pyramid


def test_tiles_have_strong_caching(url):
    r = httpx.get(f"{url}/tiles/base/0/0/0/0.webp")
    assert r.status_code == 200
    assert r.content.startswith(b"RIFF")
    assert r.headers["content-type"] == "image/webp"
    assert "immutable" in r.headers["cache-control"]
    etag = r.headers["etag"]
    r2 = httpx.get(f"{url}/tiles/base/0/0/0/0.webp", headers={"If-None-Match": etag})
    assert r2.status_code == 304
    assert httpx.head(f"{url}/tiles/base/0/0/0/0.webp").headers["etag"] == etag


@pytest.mark.parametrize("path", [
    "/tiles/base/0/0/0/1.webp",                   # outside the image
    "/tiles/base/0/0/0.webp",                     # no build in the URL
    "/tiles/../secret.txt",
    "/tiles/base/0/0/..%2F..%2F..%2Fsecret.txt",
    "/tiles/%2e%2e/0/0/0.webp",
    "/tiles/base/0/0/%2Fetc%2Fpasswd",
    "/tiles//etc/passwd/0/0.webp",
    "/tiles/base/0/0/0.txt",
    "/tiles/base/0/0/0.webp/../../../secret.txt",
    "/src/../../secret.txt",
    "/vendor/../../secret.txt",
])
def test_paths_outside_the_data_folder_are_404(url, path):
    with httpx.Client() as c:
        req = c.build_request("GET", url + path)
        req.url = req.url.copy_with(raw_path=path.encode())  # no client-side normalisation
        r = c.send(req)
    assert r.status_code == 404
    assert b"not for the web" not in r.content


def test_bad_requests_get_4xx_and_change_nothing(url, site_dir):
    base = httpx.get(f"{url}/api/traverse").json()["version"]
    cases = [
        ({"point": 99999, "x": 1, "y": 2, "base_version": base}, 404),
        ({"point": 9, "x": "NaN", "y": 2, "base_version": base}, 400),
        ({"point": 9, "x": 1, "y": True, "base_version": base}, 400),
        ({"point": 9.5, "x": 1, "y": 2, "base_version": base}, 400),
        ({"point": 9, "x": 1, "y": 2}, 400),
    ]
    for body, status in cases:
        r = write("POST", f"{url}/api/corrections", json=body)
        assert r.status_code == status, (body, r.text)
        assert r.json()["error"]
    for raw in (b'{"point": 9, "x": NaN, "y": 2, "base_version": 0}', b"{bad json", b"[1, 2]"):
        r = write("POST", f"{url}/api/corrections", content=raw,
                       headers={"content-type": "application/json"})
        assert r.status_code == 400, raw
    r = write("POST", f"{url}/api/corrections", content=b"{" + b" " * 100_000 + b"}",
                   headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert httpx.get(f"{url}/api/query", params={"x": "inf", "y": 0}).status_code == 400
    assert httpx.get(f"{url}/api/locations/abc").status_code == 400
    assert httpx.get(f"{url}/api/locations/100000").status_code == 404
    assert write("PATCH", f"{url}/api/layers/base", json={"opacity": 7}).status_code == 400
    assert write("PATCH", f"{url}/api/layers/nope", json={"opacity": 0.5}).status_code == 404
    assert httpx.get(f"{url}/api/traverse").json()["version"] == base


def test_layer_patch_persists(url, site_dir):
    r = write("PATCH", f"{url}/api/layers/base", json={"opacity": 0.25, "visible": False})
    assert r.status_code == 200
    lay = httpx.get(f"{url}/api/layers").json()[0]
    assert lay["opacity"] == 0.25 and lay["visible"] is False
    write("PATCH", f"{url}/api/layers/base", json={"opacity": 1.0, "visible": True})


def test_corrections_conflicts_and_stream(url):
    events: list[dict] = []
    connected = threading.Event()
    got_edit = threading.Event()

    def listen() -> None:
        with httpx.stream("GET", f"{url}/api/stream", timeout=10) as r:
            for line in r.iter_lines():
                if line.startswith("data:"):
                    events.append(json.loads(line[5:]))
                    connected.set()
                    if len(events) >= 2:
                        got_edit.set()
                        return

    t = threading.Thread(target=listen, daemon=True)
    t.start()
    assert connected.wait(10), "the stream sent no first event"
    tr = httpx.get(f"{url}/api/traverse").json()
    base = tr["version"]
    r = write("POST", f"{url}/api/corrections",
              json={"point": 19, "x": 25.0, "y": 3.0, "base_version": base, "user": "ann"},
              headers={"X-Rovermap-User": "mallory"})
    assert r.status_code == 200, r.text
    v = r.json()["version"]
    assert got_edit.wait(10), "the stream did not announce the correction"
    t.join(5)
    assert events[-1]["version"] == v
    assert events[-1]["event"]["point"] == 19
    stale = write("POST", f"{url}/api/corrections",
                       json={"point": 19, "x": 1.0, "y": 1.0, "base_version": base})
    assert stale.status_code == 409
    assert stale.json()["current_version"] == v
    assert "someone else" in stale.json()["error"]
    # staleness is per location: another location may be moved on the same old base
    other = write("POST", f"{url}/api/corrections",
                  json={"point": 29, "x": 1.0, "y": 1.0, "base_version": base})
    assert other.status_code == 200, other.text
    undo_stale = write("POST", f"{url}/api/undo", json={"base_version": v})
    assert undo_stale.status_code == 409  # undo is site-wide: it needs the current version
    write("POST", f"{url}/api/undo", json={"base_version": other.json()["version"]})
    v = httpx.get(f"{url}/api/traverse").json()["version"]
    tr = httpx.get(f"{url}/api/traverse").json()
    reported = np.array(tr["reported"]).reshape(-1, 2)
    anchors = {int(k): tuple(xy) for k, xy in tr["anchors"].items()}
    np.testing.assert_allclose(np.array(tr["corrected"]).reshape(-1, 2),
                               stretch(reported, anchors))
    loc = httpx.get(f"{url}/api/locations/19").json()
    assert loc["anchored"] and loc["corrected"] == [25.0, 3.0]
    # The author is the account (without accounts: the OS user), never a name in the request.
    assert loc["history"][-1]["user"] == getpass.getuser()
    r = write("POST", f"{url}/api/undo", json={"base_version": v})
    assert r.status_code == 200
    assert "19" not in httpx.get(f"{url}/api/traverse").json()["anchors"]
    r = write("POST", f"{url}/api/redo", json={"base_version": r.json()["version"]})
    assert httpx.get(f"{url}/api/traverse").json()["anchors"]["19"] == [25.0, 3.0]


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
def test_acknowledged_corrections_survive_kill_9(tmp_path, backend):
    """Kill the server mid-stream of corrections; every acknowledged one is there after."""
    with backend_env(backend) as db:
        _survive_kill_9(tmp_path, db)


def _survive_kill_9(tmp_path: Path, db: str | None) -> None:
    root = tmp_path / "site"
    make_project(root).close()
    port = free_port()
    cmd = [sys.executable, "-m", "rovermap", "--data", str(root), "serve", "--port", str(port),
           *(("--db", db) if db else ())]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    acked: dict[int, tuple[float, float]] = {}
    try:
        for _ in range(300):
            try:
                httpx.get(f"{url}/api/site", timeout=1)
                break
            except httpx.HTTPError:
                time.sleep(0.1)
        killer = threading.Timer(1.0, lambda: os.killpg(proc.pid, signal.SIGKILL))
        killer.start()
        version = 0
        with httpx.Client(timeout=2) as c:
            for i in range(100_000):
                point = (i * 7) % 200
                xy = (float(i), float(-i))
                try:
                    r = c.post(f"{url}/api/corrections", headers={"Origin": url},
                               json={"point": point, "x": xy[0], "y": xy[1],
                                     "base_version": version})
                except httpx.HTTPError:
                    break
                assert r.status_code == 200, r.text
                version = r.json()["version"]
                acked[point] = xy
        killer.join()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert len(acked) > 5, "the server was killed before any correction was acknowledged"
    p = Project(root, create=False, db=db)
    anchors = corrections.state(p).anchors
    assert corrections.version(p) >= version
    for point, xy in acked.items():
        # A later, unacknowledged move of the same point may have landed; the acknowledged
        # one is then in the log.
        moves = [e.to_xy for e in corrections.events(p) if e.point == point]
        assert xy in moves
        assert anchors[point] in moves
    with running_server(root) as u:
        assert httpx.get(f"{u}/api/traverse").json()["version"] == corrections.version(p)
