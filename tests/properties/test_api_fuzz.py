"""Fuzz every endpoint of the API (hypothesis over JSON bodies, paths and query strings):
never a 5xx, every 4xx a JSON error, and nothing invalid stored."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tests.conftest import make_project, running_server
from tests.overlay.conftest import TS, rgba, write_pyramid

from rovermap import corrections
from rovermap.project import Project

WRITES = [("POST", "/api/corrections"), ("POST", "/api/corrections/reset"),
          ("POST", "/api/undo"), ("POST", "/api/redo"), ("POST", "/api/restore"),
          ("PATCH", "/api/layers/base"), ("POST", "/api/mosaics/9/order"),
          ("POST", "/api/login"), ("POST", "/api/logout")]
READS = ["/api/site", "/api/layers", "/api/traverse", "/api/history", "/api/places",
         "/api/mosaics", "/api/me", "/api/openapi.json"]

scalars = st.none() | st.booleans() | st.integers(min_value=-(2**80), max_value=2**80) | \
    st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=20)
json_values = st.recursive(scalars, lambda c: st.lists(c, max_size=4) |
                           st.dictionaries(st.text(max_size=12), c, max_size=4), max_leaves=12)
field_names = st.sampled_from(["point", "x", "y", "base_version", "version", "where",
                               "visible", "opacity", "position", "heading_deg", "user", "name",
                               "password"])
bodies = st.dictionaries(field_names, json_values, max_size=6) | json_values


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[httpx.Client, Path]]:
    root = tmp_path_factory.mktemp("fuzz") / "site"
    p = make_project(root, n=50)
    p.add_layer("base", "Base", "image", {"kind": "image", "extent": [0, 0, 1, 1]})
    # a real one-tile mosaic pyramid, so that overlay plans are computed, not refused
    info = write_pyramid(p.tiles_dir / "mosaic-9", {(0, 0, 0): rgba(np.ones((TS, TS), bool))},
                         width=TS, height=TS, max_zoom=0, resolution=1.0,
                         extent=[0.0, 0.0, TS, TS])
    p.add_mosaic(9, "mosaic-9", "navcam/9/dem.tif", info)
    p.close()
    with running_server(root) as url, \
            httpx.Client(base_url=url, headers={"Origin": url}, timeout=10) as c:
        yield c, root


def _check(r: object) -> None:
    status = r.status_code  # type: ignore[attr-defined]
    assert status < 500, r.text  # type: ignore[attr-defined]
    if status >= 400:
        assert r.json()["error"]  # type: ignore[attr-defined]


@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(target=st.sampled_from(WRITES), body=bodies)
def test_writes_never_fail_with_5xx(client, target, body):
    c, _ = client
    method, path = target
    r = c.request(method, path, json=body)
    _check(r)
    if r.status_code == 200 and path.startswith("/api/corrections"):
        ev = r.json()["event"]
        assert ev["to"] is None or all(math.isfinite(v) and abs(v) <= 1e8 for v in ev["to"])


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(segment=st.text(alphabet=st.characters(blacklist_categories=["Cs"]), max_size=25),
       where=st.sampled_from(["/api/locations/{}", "/api/mosaics/{}/order",
                              "/api/overlay?z={}&x=0&y=0", "/api/query?x={}&y=1",
                              "/api/export?format={}", "/api/layers/{}"]))
def test_paths_and_queries_never_fail_with_5xx(client, segment, where):
    c, _ = client
    method = "POST" if where.endswith("/order") else "GET"
    from urllib.parse import quote

    r = c.request(method, where.format(quote(segment, safe="")), json={"where": "front"})
    _check(r)


def test_reads_and_what_was_stored_are_valid(client):
    c, root = client
    for path in READS:
        _check(c.get(path))
    p = Project(root)
    for e in corrections.events(p):
        assert e.to_xy is None or all(math.isfinite(v) for v in e.to_xy)
        assert "\n" not in e.user
    lay = p.layer("base")
    assert 0 <= lay["opacity"] <= 1 and abs(lay["position"]) < 2**31
