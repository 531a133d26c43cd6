"""``GET /api/export`` takes the same options as ``rovermap export``, from a real server."""

from __future__ import annotations

import io
import json
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pyogrio
import pytest

from rovermap.body import SiteFrame
from rovermap.models import Place, Traverse
from rovermap.project import Project
from tests.conftest import running_server

REPORTED = np.array([[0, 0], [8, 3], [15, 9], [22, 14], [30, 15]], dtype=float)
REFERENCE = REPORTED + [[1.0, -2.0]] * 5
REFERENCE[1] = np.nan  # one row without a reference position


@pytest.fixture(scope="module")
def url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    data = tmp_path_factory.mktemp("export-api") / "site"
    p = Project(data)
    p.set_site(SiteFrame.from_reference(-14.57, 175.47), name="Gusev")
    p.set_traverse(Traverse.from_xy(REPORTED, sol=[1, 1, 2, 2, 3], pairs=[4, 0, 4, 0, 4],
                                    corrected_xy=REFERENCE))
    p.add_places([Place("Adirondack", 10.0, 5.0, kind="rock")])
    p.close()
    with running_server(data) as u:
        yield u


def _geojson(url: str, **params: str) -> dict[str, object]:
    r = httpx.get(f"{url}/api/export", params={"format": "geojson", **params})
    assert r.status_code == 200, r.text
    assert "attachment" in r.headers["content-disposition"]
    out: dict[str, object] = json.loads(r.content)
    return out


def _kinds(doc: dict[str, object]) -> list[str]:
    feats = doc["features"]
    assert isinstance(feats, list)
    return [str(f["properties"].get("kind", f["geometry"]["type"])) for f in feats]


def test_flags_add_layers_like_the_cli(url: str) -> None:
    plain = _kinds(_geojson(url))
    both = _kinds(_geojson(url, with_reference="1", with_places="true"))
    assert "reference" not in plain and "reference" in both
    assert len(both) == len(plain) + 2  # the reference line and one place


def test_reference_writes_only_rows_with_a_reference(url: str) -> None:
    r = httpx.get(f"{url}/api/export", params={"format": "csv", "reference": "yes"})
    assert r.status_code == 200, r.text
    rows = r.text.strip().splitlines()
    assert len(rows) == 1 + 4  # header + the four rows that have a reference position
    only = httpx.get(f"{url}/api/export", params={"format": "csv", "locations_only": "1"})
    assert len(only.text.strip().splitlines()) == 1 + 3  # the three locations (>= 3 pairs)


def test_gpkg_layers(url: str, tmp_path: Path) -> None:
    r = httpx.get(f"{url}/api/export", params={"format": "gpkg", "with_reference": "1"})
    assert r.status_code == 200
    f = tmp_path / "t.gpkg"
    f.write_bytes(io.BytesIO(r.content).getvalue())
    assert [name for name, _ in pyogrio.list_layers(f)] == ["traverse", "reference", "locations"]


@pytest.mark.parametrize("params", [{"with_places": "maybe"}, {"original": "2"},
                                    {"original": "1", "reference": "1"}])
def test_bad_flags_are_400_naming_the_parameter(url: str, params: dict[str, str]) -> None:
    r = httpx.get(f"{url}/api/export", params={"format": "geojson", **params})
    assert r.status_code == 400
    err = r.json()["error"]
    assert any(k in err for k in params) or "reference" in err
