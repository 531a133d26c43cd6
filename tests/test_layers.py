"""Tests for rovermap.layers: the layer model, build ids in tile URLs, rebuilds under a server.

The rebuild test runs the real server (uvicorn in a subprocess), rebuilds a basemap
(``add_image_layer(replace=True)``, what ``basemap add --replace`` does) and a Navcam mosaic
(its tiles built and registered as ``navcam add --force`` does) from this process, and
checks what a client sees: a version bump on the SSE stream, new tile URLs with the new
bytes, and old URLs that never answer with new bytes.  The page's URL builder
(``web/src/tilegrid.js``) is run with node on the server's own ``/api/layers`` answer.
"""

from __future__ import annotations

import importlib.util
import json
import queue
import shutil
import subprocess
import threading
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from rovermap.layers import LEGACY_BUILD, Layer, PyramidInfo, is_build_id, pyramid_dir, tile_url
from rovermap.navcam.products import _build_tiles, mosaic_id, register
from rovermap.pyramid import add_image_layer
from tests.conftest import make_project, running_server

_spec = importlib.util.spec_from_file_location(
    "pyramid_rasters", Path(__file__).parent / "data" / "pyramid_rasters.py")
assert _spec is not None and _spec.loader is not None
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)

WEB = Path(__file__).parents[1] / "web"


def test_layer_from_rows() -> None:
    info = {"build": "bs1x2k0ab12cd", "ext": "webp", "tile_size": 256, "max_zoom": 3,
            "format": "webp", "width": 2000, "height": 1000, "resolution": 0.25,
            "extent": [0, 0, 500, 250]}
    lay = Layer.from_row({"id": "gale", "name": "Gale", "kind": "image", "position": 2,
                          "visible": 0, "opacity": 0.5, "source": "/x.tif", "info": info})
    assert (lay.id, lay.build, lay.position, lay.visible, lay.opacity) == \
        ("gale", "bs1x2k0ab12cd", 2, False, 0.5)
    assert lay.pyramid == PyramidInfo(256, 3, "webp", "webp", 2000, 1000, 0.25,
                                      (0.0, 0.0, 500.0, 250.0))
    assert lay.tile_url == tile_url("gale", "bs1x2k0ab12cd", "webp") == \
        "/tiles/gale/bs1x2k0ab12cd/{z}/{x}/{y}.webp"
    assert lay.folder(Path("/d/tiles")) == Path("/d/tiles/gale/bs1x2k0ab12cd")
    old = Layer.from_row({"id": "m", "kind": "mosaic", "info": {"ext": "png"}})
    assert old.build == LEGACY_BUILD and old.tile_url == "/tiles/m/0/{z}/{x}/{y}.png"
    assert pyramid_dir(Path("/d/tiles"), "m", LEGACY_BUILD) == Path("/d/tiles/m")
    with pytest.raises(Exception, match="bad build"):
        Layer.from_row({"id": "x", "kind": "image", "info": {"build": "../../etc"}})
    with pytest.raises(Exception, match="unknown kind"):
        Layer.from_row({"id": "x", "kind": "vector", "info": {}})
    assert not is_build_id("12") and not is_build_id("b12")


# -- a rebuild under a running server -------------------------------------------------------------
def _mosaic(root: Path, point: int, level: int, site: Any) -> dict[str, Any]:
    """Build location ``point``'s mosaic the way ``build_location`` does (a new build with a
    pending marker, then product.json), from a small overhead image of grey ``level``."""
    img = np.full((2, 300, 300), 255, np.uint8)
    img[0] = level
    (root / "navcam" / str(point)).mkdir(parents=True, exist_ok=True)
    over = R.write_geotiff(root / "navcam" / str(point) / "overhead.tif", img, crs=None)
    info = _build_tiles(root, point, over, site)
    prod = {"point": point, "layer_id": mosaic_id(point), "dem": f"navcam/{point}/dem.tif",
            "info": info}
    (root / "navcam" / str(point) / "product.json").write_text(json.dumps(prod))
    return prod


def _stream(client: httpx.Client, url: str, events: queue.Queue[dict[str, Any]]) -> None:
    """Put every SSE ``version`` event's data on ``events`` until ``client`` is closed."""
    try:
        with client.stream("GET", f"{url}/api/stream") as r:
            for line in r.iter_lines():
                if line.startswith("data:"):
                    events.put(json.loads(line[5:]))
    except (httpx.HTTPError, RuntimeError, OSError):  # closed by the test, or the server left
        return


def _wait_event(events: queue.Queue[dict[str, Any]], key: str, above: int) -> dict[str, Any]:
    while True:
        got = events.get(timeout=20)
        if int(got.get(key, 0)) > above:
            return got


def _js_templates(entries: list[dict[str, Any]]) -> list[str]:
    """``entryTemplate`` of web/src/tilegrid.js on each entry, run by node."""
    node = shutil.which("node")
    if node is None:
        pytest.fail("node is not installed (the web tests need node 20)")
    code = ("import { entryTemplate } from './src/tilegrid.js';\n"
            "const entries = JSON.parse(process.argv[1]);\n"
            "console.log(JSON.stringify(entries.map(entryTemplate)));\n")
    out = subprocess.run([node, "--input-type=module", "-e", code, json.dumps(entries)],
                         cwd=WEB, capture_output=True, text=True, check=True).stdout
    got: list[str] = json.loads(out)
    return got


@pytest.mark.slow
def test_rebuilt_layers_are_new_everywhere(tmp_path: Path) -> None:
    root = tmp_path / "site"
    p = make_project(root)
    plain: dict[str, Any] = {"pixel_size": 0.5, "origin": (-60.0, 40.0), "fmt": "png",
                             "progress": False}
    first = add_image_layer(p, R.write_geotiff(tmp_path / "a.tif", R.texture(240, 160, 1),
                                               crs=None), name="base", **plain)
    site = p.site
    assert site is not None
    register(p, _mosaic(root, 9, 60, site))
    p.close()
    with running_server(root) as url:
        layers = httpx.get(f"{url}/api/layers").json()
        mosaics = httpx.get(f"{url}/api/mosaics").json()
        # the page builds the same URLs as the server
        assert _js_templates(layers + mosaics) == [e["tile_url"] for e in layers + mosaics]
        (base,) = layers
        (mosaic,) = mosaics
        assert base["tile_url"] == f"/tiles/base/{first['info']['build']}/{{z}}/{{x}}/{{y}}.png"
        old_base = base["tile_url"].format(z=0, x=0, y=0)
        old_mosaic = mosaic["tile_url"].format(z=0, x=0, y=0)
        a_base, a_mosaic = httpx.get(url + old_base), httpx.get(url + old_mosaic)
        assert a_base.status_code == a_mosaic.status_code == 200
        assert "immutable" in a_base.headers["cache-control"]

        events: queue.Queue[dict[str, Any]] = queue.Queue()
        client = httpx.Client(timeout=httpx.Timeout(5.0, read=30.0))
        reader = threading.Thread(target=_stream, args=(client, url, events), daemon=True)
        reader.start()
        v0 = events.get(timeout=20)                                  # the stream's first event

        # rebuild both, from another process's point of view (this one)
        from rovermap.project import Project

        p = Project(root)
        second = add_image_layer(p, R.write_geotiff(tmp_path / "b.tif",
                                                    R.texture(240, 160, 3), crs=None),
                                 name="base", replace=True, **plain)
        register(p, _mosaic(root, 9, 200, site))
        got = _wait_event(events, "layers_version", int(v0["layers_version"]))
        if int(got["mosaics_version"]) <= int(v0["mosaics_version"]):
            _wait_event(events, "mosaics_version", int(v0["mosaics_version"]))
        client.close()  # the page would now refetch /api/layers and /api/mosaics
        reader.join(10)

        layers2 = httpx.get(f"{url}/api/layers").json()
        mosaics2 = httpx.get(f"{url}/api/mosaics").json()
        assert [e["id"] for e in layers2] == ["base"] and len(mosaics2) == 1
        assert _js_templates(layers2 + mosaics2) == [e["tile_url"] for e in layers2 + mosaics2]
        for old_entry, new_entry, old_url, before, kind in (
                (base, layers2[0], old_base, a_base, "base"),
                (mosaic, mosaics2[0], old_mosaic, a_mosaic, "mosaic")):
            assert new_entry["tile_url"] != old_entry["tile_url"], kind
            new_url = new_entry["tile_url"].format(z=0, x=0, y=0)
            lay = Layer.from_row({"id": new_entry.get("layer_id", new_entry.get("id")),
                                  "kind": "mosaic" if kind == "mosaic" else "image",
                                  "info": new_entry["info"]})
            on_disk = (lay.folder(p.tiles_dir) / "0" / "0" / "0.png").read_bytes() \
                if kind == "base" else (lay.folder(p.tiles_dir) / "0/0/0.webp").read_bytes()
            fresh = httpx.get(url + new_url)
            assert fresh.status_code == 200 and fresh.content == on_disk, kind
            assert fresh.content != before.content, kind
            assert fresh.headers["etag"] != before.headers["etag"] or old_url != new_url
            again = httpx.get(url + old_url)                         # old URL: never new bytes
            assert again.status_code == 404 or again.content == before.content, kind
            assert again.content != fresh.content, kind
        assert second["info"]["build"] in layers2[0]["tile_url"]
        # the old builds are gone from disk (only the new ones remain)
        assert [d.name for d in (p.tiles_dir / "base").iterdir()] == [second["info"]["build"]]
        assert [d.name for d in (p.tiles_dir / "mosaic-9").iterdir()] == \
            [mosaics2[0]["info"]["build"]]
