"""The map page from the package's built front end; a clear warning when it is missing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import httpx

from rovermap.server.app import create_app
from rovermap.server.frontend import frontend_problem, package_static
from rovermap.server.settings import Settings
from tests.conftest import make_project, run_async


def _get(app: Any, *requests: tuple[str, dict[str, str]]) -> list[httpx.Response]:
    """GET each (path, headers) from the ASGI app in process."""
    async def run() -> list[httpx.Response]:
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app),
                                     base_url="http://127.0.0.1") as c:
            return [await c.get(p, headers=h) for p, h in requests]

    return run_async(run())


def _built(tmp_path: Path) -> Path:
    static = tmp_path / "static"
    (static / "assets").mkdir(parents=True)
    (static / "index.html").write_text("<!doctype html><script src='/assets/main-AB.js'>")
    (static / "assets" / "main-AB.js").write_text("console.log(1)")
    import gzip

    (static / "assets" / "main-AB.js.gz").write_bytes(gzip.compress(b"console.log(1)"))
    return static


def test_serves_the_built_page_and_immutable_assets(tmp_path, capsys):
    make_project(tmp_path / "site").close()
    app = create_app(Settings(data=tmp_path / "site", static_dir=_built(tmp_path)))
    assert "warning" not in capsys.readouterr().err
    r, js, plain, *bad = _get(app, ("/", {}),
                              ("/assets/main-AB.js", {"Accept-Encoding": "gzip"}),
                              ("/assets/main-AB.js", {"Accept-Encoding": "identity"}),
                              ("/src/main.js", {}), ("/vendor/ol/ol.css", {}),
                              ("/assets/%2e%2e/index.html", {}))
    assert r.status_code == 200 and "main-AB.js" in r.text
    assert r.headers["cache-control"] == "no-cache"
    assert js.text == "console.log(1)" and js.headers["content-encoding"] == "gzip"
    assert "immutable" in js.headers["cache-control"]
    assert js.headers["content-type"].startswith("text/javascript")
    assert plain.text == "console.log(1)" and "content-encoding" not in plain.headers
    assert [b.status_code for b in bad] == [404, 404, 404]


def test_warns_at_start_when_the_front_end_is_missing(tmp_path, capsys):
    make_project(tmp_path / "site").close()
    app = create_app(Settings(data=tmp_path / "site", static_dir=tmp_path / "none"))
    err = capsys.readouterr().err
    assert "rovermap: warning: the front end is not built" in err and "make web" in err
    r, site = _get(app, ("/", {}), ("/api/site", {}))
    assert r.status_code == 404 and "not built" in r.json()["error"]
    assert site.status_code == 200


def test_the_package_has_its_front_end():
    """`make web` (a dependency of `make test`) builds it into the package folder."""
    assert frontend_problem(package_static()) is None
