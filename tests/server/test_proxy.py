"""Behind a trusted proxy (`serve --forwarded-allow-ips`) https requests get a Secure cookie."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.conftest import make_project
from tests.server.test_security import PASSWORD, _users_cli, serving

HTTPS = {"X-Forwarded-Proto": "https", "X-Forwarded-For": "203.0.113.7"}


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("proxy") / "site"
    make_project(root).close()
    r = _users_cli(root, "add", "eddie", "--role", "editor", stdin=PASSWORD + "\n")
    assert r.returncode == 0, r.stderr
    return root


def _login_cookie(url: str, origin: str) -> httpx.Response:
    return httpx.post(f"{url}/api/login", json={"name": "eddie", "password": PASSWORD},
                      headers={**HTTPS, "Origin": origin})


@pytest.fixture(scope="module")
def trusting(site: Path) -> Iterator[str]:
    """The default: the proxy on this machine (127.0.0.1, like nginx beside it) is trusted."""
    with serving(site) as url:
        yield url


@pytest.fixture(scope="module")
def distrusting(site: Path) -> Iterator[str]:
    """Only a proxy at 192.0.2.1 is trusted: our X-Forwarded-Proto is ignored."""
    with serving(site, "--forwarded-allow-ips", "192.0.2.1") as url:
        yield url


def test_https_through_a_trusted_proxy_gets_a_secure_cookie(trusting: str) -> None:
    r = _login_cookie(trusting, trusting.replace("http://", "https://"))
    assert r.status_code == 200, r.text
    assert "secure" in r.headers["set-cookie"].lower()


def test_forwarded_headers_from_an_untrusted_peer_are_ignored(distrusting: str) -> None:
    # the scheme stays http: the cookie must not claim https (a browser would then drop it)
    r = _login_cookie(distrusting, distrusting)
    assert r.status_code == 200, r.text
    assert "secure" not in r.headers["set-cookie"].lower()
    me = httpx.get(f"{distrusting}/api/me", cookies=r.cookies)
    assert me.json()["name"] == "eddie"
