"""`rovermap deploy nginx` writes a configuration a real nginx runs with."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time

import httpx
import pytest

from tests.conftest import free_port, make_project, running_server

NGINX = shutil.which("nginx") or ("/usr/sbin/nginx" if os.path.exists("/usr/sbin/nginx") else None)


@pytest.mark.slow
def test_nginx_serves_tiles_and_proxies_the_api(tmp_path):
    if NGINX is None:
        pytest.fail("nginx is not installed: `make test` installs it (apt-get install nginx)")
    root = tmp_path / "site"
    p = make_project(root)
    # a registered layer (the project removes tiles of layers it does not list when opened)
    p.add_layer("base", "Base", "image", {"kind": "image", "ext": "webp", "tile_size": 256,
                                          "max_zoom": 3, "extent": [0, 0, 1, 1]})
    p.close()
    tdir = root / "tiles" / "base" / "3" / "1"
    tdir.mkdir(parents=True)
    (tdir / "2.webp").write_bytes(b"RIFF-tile-bytes")
    (root / "secret.txt").write_text("private")
    app_port, web_port = free_port(), free_port()
    cmd = [sys.executable, "-m", "rovermap", "--data", str(root), "deploy", "nginx",
           "--listen", f"127.0.0.1:{web_port}", "--upstream", f"127.0.0.1:{app_port}"]
    if os.geteuid() == 0:
        cmd += ["--user", "root"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    conf = root / "nginx" / "nginx.conf"
    assert str(conf) in out
    prefix = root / "nginx"
    assert NGINX is not None
    subprocess.run([NGINX, "-t", "-p", str(prefix), "-c", str(conf)], check=True,
                   capture_output=True)
    nginx = subprocess.Popen([NGINX, "-p", str(prefix), "-c", str(conf), "-g", "daemon off;"])
    try:
        with running_server(root, port=app_port):
            base = f"http://127.0.0.1:{web_port}"
            for _ in range(100):
                try:
                    r = httpx.get(f"{base}/tiles/base/0/3/1/2.webp")  # 0: pre-build layout
                    break
                except httpx.HTTPError:
                    time.sleep(0.1)
            assert r.status_code == 200 and r.content == b"RIFF-tile-bytes"
            assert r.headers["content-type"] == "image/webp"
            assert "immutable" in r.headers["cache-control"] and r.headers["etag"]
            assert httpx.get(f"{base}/tiles/base/0/3/1/9.webp").status_code == 404
            assert httpx.get(f"{base}/tiles/base/3/1/2.webp").status_code == 404  # no build
            build = root / "tiles" / "base" / "bs1x2k0ab12cd" / "3" / "1"
            build.mkdir(parents=True)
            (build / "2.webp").write_bytes(b"RIFF-new-build")
            r = httpx.get(f"{base}/tiles/base/bs1x2k0ab12cd/3/1/2.webp")
            assert r.status_code == 200 and r.content == b"RIFF-new-build"
            assert "immutable" in r.headers["cache-control"]
            assert httpx.get(f"{base}/tiles/../secret.txt").status_code in (400, 404)
            assert httpx.get(f"{base}/secret.txt").status_code == 404  # proxied: app says 404
            assert httpx.get(f"{base}/api/site").json()["name"] == "Test site"
    finally:
        nginx.terminate()
        nginx.wait(10)


@pytest.mark.slow
def test_nginx_with_accounts_guards_tiles_and_passes_page_writes(tmp_path):
    """Behind nginx: a write from the page's origin passes the app's same-origin check, and
    with accounts nginx serves a tile only to a logged-in client."""
    if NGINX is None:
        pytest.fail("nginx is not installed: `make test` installs it (apt-get install nginx)")
    from rovermap.db import accounts

    root = tmp_path / "site"
    p = make_project(root)
    p.add_layer("base", "Base", "image", {"kind": "image", "ext": "webp", "tile_size": 256,
                                          "max_zoom": 3, "extent": [0, 0, 1, 1]})
    accounts.add_user(p, "eddie", "editor", "a long password")
    token = accounts.new_token(p, "eddie")
    p.close()
    tdir = root / "tiles" / "base" / "3" / "1"
    tdir.mkdir(parents=True)
    (tdir / "2.webp").write_bytes(b"RIFF-tile-bytes")
    app_port, web_port = free_port(), free_port()
    cmd = [sys.executable, "-m", "rovermap", "--data", str(root), "deploy", "nginx",
           "--listen", f"127.0.0.1:{web_port}", "--upstream", f"127.0.0.1:{app_port}"]
    if os.geteuid() == 0:
        cmd += ["--user", "root"]
    subprocess.run(cmd, capture_output=True, text=True, check=True)
    prefix, conf = root / "nginx", root / "nginx" / "nginx.conf"
    assert "auth_request" in conf.read_text()
    nginx = subprocess.Popen([NGINX, "-p", str(prefix), "-c", str(conf), "-g", "daemon off;"])
    base = f"http://127.0.0.1:{web_port}"
    port_cmd = [sys.executable, "-m", "rovermap", "--data", str(root), "serve", "--port",
                str(app_port), "--workers", "1"]
    app = subprocess.Popen(port_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(300):
            try:
                if httpx.get(f"{base}/api/me").status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        tile = f"{base}/tiles/base/0/3/1/2.webp"
        assert httpx.get(tile).status_code == 401
        auth = {"Authorization": f"Bearer {token}"}
        r = httpx.get(tile, headers=auth)
        assert r.status_code == 200 and r.content == b"RIFF-tile-bytes"
        c = httpx.Client(base_url=base, headers={"Origin": base})
        assert c.post("/api/login", json={"name": "eddie",
                                          "password": "a long password"}).status_code == 200
        assert c.get(tile.removeprefix(base)).status_code == 200  # the session cookie
        v = c.get("/api/traverse").json()["version"]
        r = c.post("/api/corrections", json={"point": 3, "x": 1.0, "y": 1.0, "base_version": v})
        assert r.status_code == 200, r.text
        assert r.json()["event"]["user"] == "eddie"
    finally:
        app.terminate()
        app.wait(10)
        nginx.terminate()
        nginx.wait(10)
