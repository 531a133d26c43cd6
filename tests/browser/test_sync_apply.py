"""A page follows other people's corrections from the change stream itself: a move or reset
that follows the version it shows is applied with the fabric stretch, without reloading the
traverse, and the path it draws is the server's; an undo (or anything else) reloads.

Runs on its own copy of the browser project and its own server (it writes corrections).
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from tests.conftest import running_server

from .conftest import REPO, VIEWPORT, MapPage

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def own_server(project_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    root = tmp_path_factory.mktemp("sync-apply") / "data"
    shutil.copytree(project_dir, root)
    with running_server(root, env={"ROVERMAP_WEB_DIR": str(REPO / "web")}) as url:
        yield url


def _write(url: str, path: str, body: dict[str, Any]) -> dict[str, Any]:
    r = httpx.post(f"{url}{path}", json=body, headers={"Origin": url})
    assert r.status_code == 200, r.text
    out: dict[str, Any] = r.json()
    return out


def _server_path(url: str) -> np.ndarray:
    return np.array(httpx.get(f"{url}/api/traverse").json()["corrected"]).reshape(-1, 2)


def _page_path(mp: MapPage) -> np.ndarray:
    return np.array(mp.js("Array.from(rm.traverse.data.corrected)")).reshape(-1, 2)


def test_corrections_from_elsewhere_are_applied_without_a_reload(
        browser: Any, own_server: str) -> None:
    url = own_server
    ctx = browser.new_context(viewport=VIEWPORT)
    mp = MapPage(ctx.new_page(), url).open()
    try:
        start = mp.js("[rm.sync.reloads, rm.sync.applied, rm.sync.version]")
        reloads, applied, version = start
        t = httpx.get(f"{url}/api/traverse").json()
        a, b = (int(i) for i in t["locations"][3:5])
        # the first location is selected: it stays where it is (the start of the traverse),
        # so its details are not fetched again for edits elsewhere
        mp.js("rm.select(0)")
        mp.page.wait_for_selector("#details:not([hidden])", timeout=10000)
        # counted as the page calls fetch: the same task that shows the new version
        mp.page.evaluate("""() => { const f = window.fetch; window.detailFetches = [];
            window.fetch = (u, ...a) => { if (String(u).includes('/api/locations/'))
              window.detailFetches.push(String(u)); return f(u, ...a); }; }""")
        # two people elsewhere move two locations and reset one: three events in a row
        v = version
        for body in ({"point": a, "x": t["corrected"][2 * a] + 3.0,
                      "y": t["corrected"][2 * a + 1] - 2.0},
                     {"point": b, "x": t["corrected"][2 * b] - 1.5,
                      "y": t["corrected"][2 * b + 1] + 4.0}):
            v = _write(url, "/api/corrections", {**body, "base_version": v})["version"]
        v = _write(url, "/api/corrections/reset", {"point": a, "base_version": v})["version"]
        mp.page.wait_for_function(f"() => window.rovermap.sync.version >= {v}")
        assert mp.js("[rm.sync.reloads, rm.sync.applied]") == [reloads, applied + 3]
        assert mp.js("rm.traverse.selected") == 0
        assert mp.page.evaluate("() => window.detailFetches") == []
        assert np.allclose(_page_path(mp), _server_path(url), atol=1e-9, rtol=0)
        assert sorted(mp.js("Array.from(rm.traverse.data.anchors.keys())")) == \
            sorted(int(k) for k in httpx.get(f"{url}/api/traverse").json()["anchors"])
        # an undo is not computed here: the page reloads, and still shows the server's path
        v = _write(url, "/api/undo", {"base_version": v})["version"]
        mp.page.wait_for_function(f"() => window.rovermap.sync.version >= {v}")
        mp.page.wait_for_function(f"() => window.rovermap.sync.reloads > {reloads}")
        mp.settle()
        assert np.allclose(_page_path(mp), _server_path(url), atol=1e-9, rtol=0)
        assert not mp.errors, mp.errors
    finally:
        ctx.close()
