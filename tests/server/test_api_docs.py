"""docs/api.md cannot go stale: every route of the app is documented there, and every endpoint
documented there is served.

Endpoints are written in the docs as `` `METHOD /path` `` with the route's own parameter names
(``/api/layers/{layer}``), e.g. in the first column of each table.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
from starlette.applications import Starlette
from starlette.routing import Mount, Route

from rovermap.layers import tile_url
from rovermap.server.app import create_app
from rovermap.server.settings import Settings
from tests.conftest import make_project

DOCS = Path(__file__).resolve().parents[2] / "docs" / "api.md"
METHODS = ("GET", "POST", "PATCH", "PUT", "DELETE")
ENDPOINT = re.compile(r"`(GET|POST|PATCH|PUT|DELETE) (/[^`\s?]*)")
TILES = "/tiles/{layer}/{build}/{z}/{x}/{y}.{ext}"
"""The tile fast path (``server/tiles.py``): ASGI middleware, not a route."""


def _starlette(app: Any) -> Starlette:
    """The Starlette app inside the middleware (Guard -> TileMiddleware -> Starlette)."""
    while not isinstance(app, Starlette):
        app = app.app
    return app


@pytest.fixture(scope="module")
def routes(tmp_path_factory) -> list[tuple[str, str]]:
    """(method, path) of every endpoint of the app, HEAD left out; a mount as ``path/{name}``."""
    root = tmp_path_factory.mktemp("apidocs")
    make_project(root / "site").close()
    static = root / "static"  # a built front end, so that /assets is mounted
    (static / "assets").mkdir(parents=True)
    (static / "index.html").write_text("<!doctype html>")
    app = create_app(Settings(data=root / "site", static_dir=static))
    star = _starlette(app)
    try:
        out = []
        for r in star.routes:
            if isinstance(r, Route):
                out += [(m, r.path) for m in sorted(r.methods or ()) if m != "HEAD"]
            elif isinstance(r, Mount):
                out.append(("GET", f"{r.path}/{{name}}"))
            else:
                raise AssertionError(f"unexpected route type {type(r).__name__}: {r!r}")
        return out
    finally:
        star.state.site.project.close()


def documented() -> set[tuple[str, str]]:
    return set(ENDPOINT.findall(DOCS.read_text(encoding="utf-8")))


def test_every_route_is_documented(routes):
    missing = sorted({f"{m} {p}" for m, p in routes} - {f"{m} {p}" for m, p in documented()})
    assert not missing, (f"routes of the app missing from {DOCS} (write them as `METHOD /path` "
                         f"with the route's parameter names): {missing}")


def test_every_documented_endpoint_is_served(routes):
    served = {*routes, ("GET", TILES)}
    stale = sorted(f"{m} {p}" for m, p in documented() - served)
    assert not stale, f"{DOCS} documents endpoints the app does not serve: {stale}"


def test_tile_urls_are_documented_as_served():
    """The documented tile path is the one :func:`rovermap.layers.tile_url` builds."""
    url = tile_url("{layer}", "{build}", "{ext}")
    assert url == "/tiles/{layer}/{build}/{z}/{x}/{y}.{ext}" == TILES
    assert ("GET", TILES) in documented()


def test_the_docs_name_every_status_code_the_server_sends():
    text = DOCS.read_text(encoding="utf-8")
    for code in (400, 401, 403, 404, 405, 409, 413, 429, 500, 507):
        assert f"| {code} |" in text, f"status {code} is not in the error table of {DOCS}"
