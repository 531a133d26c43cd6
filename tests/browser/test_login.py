"""A team server in the browser: the login form, the session cookie, the page's own writes."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from tests.conftest import make_project
from tests.server.test_security import serving

from rovermap.db import accounts

PASSWORD = "a browser password"


@pytest.fixture(scope="module")
def team_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    root: Path = tmp_path_factory.mktemp("browser-team") / "site"
    p = make_project(root)
    accounts.add_user(p, "eddie", "editor", PASSWORD)
    p.close()
    with serving(root) as url:
        yield url


def test_login_form_then_the_page_writes_as_the_account(browser, team_server):
    ctx = browser.new_context()
    page = ctx.new_page()
    try:
        page.goto(team_server + "/")
        page.wait_for_selector("form#login", timeout=15000)
        page.fill("form#login input[name=name]", "eddie")
        page.fill("form#login input[name=password]", "wrong password")
        page.click("form#login button[type=submit]")
        page.wait_for_selector("form#login .login-error:not(:empty)", timeout=10000)
        assert "wrong name or password" in page.inner_text("form#login .login-error")
        page.fill("form#login input[name=password]", PASSWORD)
        with page.expect_navigation(timeout=15000):
            page.click("form#login button[type=submit]")
        page.wait_for_selector("body[data-ready=true]", timeout=15000)
        assert page.query_selector("form#login") is None
        cookie = next(c for c in ctx.cookies() if c["name"] == "rovermap_session")
        assert cookie["httpOnly"] and cookie["sameSite"] == "Strict"
        assert page.evaluate("document.cookie").find("rovermap_session") < 0
        # A write as the page makes it (same origin, JSON): accepted, signed by the account.
        result = page.evaluate("""async () => {
            const t = await (await fetch('/api/traverse')).json();
            const r = await fetch('/api/corrections', {method: 'POST',
                headers: {'Content-Type': 'application/json'},
                body: JSON.stringify({point: 5, x: 1, y: 2, base_version: t.version})});
            return {status: r.status, body: await r.text()};
        }""")
        assert result["status"] == 200, result
        assert json.loads(result["body"])["event"]["user"] == "eddie"
    finally:
        ctx.close()
