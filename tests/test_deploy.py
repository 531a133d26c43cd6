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


def test_nginx_serves_tiles_and_proxies_the_api(tmp_path):
    if NGINX is None:
        pytest.fail("nginx is not installed: `make test` installs it (apt-get install nginx)")
    root = tmp_path / "site"
    make_project(root).close()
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
                    r = httpx.get(f"{base}/tiles/base/3/1/2.webp")
                    break
                except httpx.HTTPError:
                    time.sleep(0.1)
            assert r.status_code == 200 and r.content == b"RIFF-tile-bytes"
            assert r.headers["content-type"] == "image/webp"
            assert "immutable" in r.headers["cache-control"] and r.headers["etag"]
            assert httpx.get(f"{base}/tiles/base/3/1/9.webp").status_code == 404
            assert httpx.get(f"{base}/tiles/../secret.txt").status_code in (400, 404)
            assert httpx.get(f"{base}/secret.txt").status_code == 404  # proxied: app says 404
            assert httpx.get(f"{base}/api/site").json()["name"] == "Test site"
    finally:
        nginx.terminate()
        nginx.wait(10)
