"""A layer rebuilt under a running server and an open page (issue 14): the page follows the
change stream and shows the new build, with no reload.

On a copy of the browser project (the rebuilds must not change the shared one) with one real
Navcam mosaic built by ``rovermap navcam add`` from a small synthetic point cloud:

* the basemap is rebuilt from an inverted image by ``rovermap basemap add --replace`` (a real
  subprocess): the page's basemap canvas then shows the inverse of what it showed, its tiles
  come from the new build's URLs and the old build's are not requested any more;
* the mosaic is rebuilt from the inverted cloud by ``rovermap navcam add --force``: the same
  for the mosaics' canvas and the mosaic's tile URLs.
"""

from __future__ import annotations

import importlib.util
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import numpy as np
import pytest
from tests.conftest import running_server

HERE = Path(__file__).resolve().parent


def _load(name: str, file: str) -> Any:
    spec = importlib.util.spec_from_file_location(name, HERE / file)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


CONF = _load("rovermap_browser_conf_rebuild", "conftest.py")
OVERLAY = _load("rovermap_browser_overlay_rebuild", "test_overlay.py")
BASEMAP = "hirise-synthetic"
BASEMAP_NAME = "HiRISE (synthetic)"

# the page's canvases, sampled every STEP pixels: [[r, g, b, a], ...] rows first
SAMPLE_JS = """([which, step]) => {
  const rm = window.rovermap;
  const c = which === 'mosaics' ? rm.mosaics.canvas
    : document.querySelector('.rm-basemap canvas');
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  const out = [];
  for (let y = 0; y < c.height; y += step) {
    const row = [];
    for (let x = 0; x < c.width; x += step) {
      const i = (y * c.width + x) * 4;
      row.push([d[i], d[i + 1], d[i + 2], d[i + 3]]);
    }
    out.push(row);
  }
  return out;
}"""


def _rovermap(root: Path, *args: str) -> None:
    r = subprocess.run([*CONF._rovermap(), "--data", str(root), *args], capture_output=True,
                       text=True, timeout=180)
    assert r.returncode == 0, f"rovermap {' '.join(args)} failed:\n{r.stderr[-3000:]}"


def _write_cloud(path: Path, inverted: bool) -> None:
    """A 20 m disc of flat ground, striped (rover-relative ENU; readers.py's npz)."""
    g = np.linspace(-10.0, 10.0, 200)
    x, y = np.meshgrid(g, g)
    inside = np.hypot(x, y) < 10.0
    pts = np.stack([x[inside], y[inside], np.zeros(int(inside.sum()))], axis=1)
    inten = 0.5 + 0.4 * np.sin(2.0 * x[inside]) * np.cos(0.7 * y[inside])
    np.savez(path, points=pts, intensity=1.0 - inten if inverted else inten)


@pytest.fixture(scope="module")
def site(project_dir: Path, server: str, tmp_path_factory: pytest.TempPathFactory
         ) -> Iterator[dict[str, Any]]:
    """A copy of the browser project with one built Navcam mosaic, served on its own."""
    from rovermap.project import Project

    root = tmp_path_factory.mktemp("rebuild") / "data"
    OVERLAY._copy_project(project_dir, root)
    p = Project(root, create=False)
    trav = p.traverse()
    assert trav is not None
    taken = {int(m["point"]) for m in p.mosaics()}
    p.close()
    point = next(int(i) for i in np.flatnonzero(trav.pairs >= 3) if int(i) not in taken)
    clouds = root.parent / "clouds"
    clouds.mkdir()
    _write_cloud(clouds / f"cloud_p{point}.npz", inverted=False)
    _rovermap(root, "navcam", "add", str(clouds), "--point-by-name", "--workers", "0",
              "--no-progress")
    with running_server(root, log=root.parent / "server-rebuild.log") as base:
        yield {"root": root, "base": base, "point": point, "clouds": clouds,
               "xy": [float(v) for v in trav.xy[point]]}


def _open(browser: Any, base: str, prefix: str) -> tuple[Any, Any, list[str]]:
    """A new page on ``base`` recording the paths of tile requests starting with ``prefix``."""
    ctx = browser.new_context(viewport=CONF.VIEWPORT)
    page = ctx.new_page()
    seen: list[str] = []
    page.on("request", lambda req: seen.append(urlparse(req.url).path)
            if urlparse(req.url).path.startswith(prefix) else None)
    mp = CONF.MapPage(page, base).open()
    mp.page.evaluate("() => { window.__notReloaded = true; }")
    return ctx, mp, seen


def _build_of(path: str) -> str:
    """The build id of a tile path /tiles/<layer>/<build>/z/x/y.ext."""
    return path.split("/")[3]


def _sample(mp: Any, which: str, step: int = 6) -> np.ndarray:
    return np.asarray(mp.page.evaluate(SAMPLE_JS, [which, step]), dtype=np.float64)


def _screen(mp: Any, name: str) -> np.ndarray:
    """The map's grey levels on the screen (a screenshot of #map, also saved as ``name``)."""
    import io

    from PIL import Image

    CONF.SCREENSHOTS.mkdir(exist_ok=True)
    png = mp.page.locator("#map").screenshot(path=str(CONF.SCREENSHOTS / f"{name}.png"))
    return np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=np.float64)


def _grey(a: np.ndarray) -> np.ndarray:
    return a[..., :3].mean(axis=-1)


def _wait_until(mp: Any, check: Any, what: str, timeout_ms: int = 20000) -> None:
    """Poll ``check()`` (Python) while the page runs, until true."""
    for _ in range(timeout_ms // 100):
        if check():
            return
        mp.page.wait_for_timeout(100)
    raise AssertionError(f"timed out waiting for {what}")


def test_rebuilt_basemap_shows_live(browser: Any, site: dict[str, Any]) -> None:
    root, base = site["root"], site["base"]
    ctx, mp, seen = _open(browser, base, f"/tiles/{BASEMAP}/")
    try:
        layers = mp.js("rm.api.getLayers()")
        old = next(e for e in layers if e["id"] == BASEMAP)["info"]["build"]
        others = [e["id"] for e in layers if e["id"] != BASEMAP]
        # the basemap alone on its canvas (the DEM's hillshade hidden on this page only)
        mp.js("(arg.forEach((id) => rm.byId.get(id).setVisible(false)), true)", others)
        mp.settle()
        assert seen and {_build_of(p) for p in seen} == {old}
        before = _sample(mp, "basemap")
        shown = before[..., 3] > 250
        assert shown.sum() > 2000, "no basemap on the basemaps' canvas"

        # the inverted picture, georeferenced as the original (the demo's GeoTIFF)
        import rasterio

        with rasterio.open(root / "demo" / "basemap.tif") as src:
            profile, img = {**src.profile, "interleave": "pixel"}, src.read()
        inverted = root.parent / "basemap-inverted.tif"
        with rasterio.open(inverted, "w", **profile) as dst:
            dst.write(np.iinfo(img.dtype).max - img)
        _rovermap(root, "basemap", "add", str(inverted), "--name", BASEMAP_NAME, "--replace",
                  "--no-progress")
        new = next(e for e in mp.js("rm.api.getLayers()") if e["id"] == BASEMAP)["info"]["build"]
        assert new != old

        # the page follows: one basemap layer again, on the new build's source
        mp.page.wait_for_function(
            """([id, build]) => {
              const rm = window.rovermap;
              const ls = rm.map.getLayers().getArray().filter((l) => l.get('id') === id);
              return rm.layersync.applied >= 1 && ls.length === 1 && ls[0] === rm.byId.get(id)
                && ls[0].getSource().getUrls()[0].includes(`/${build}/`);
            }""", arg=[BASEMAP, new], timeout=30000)
        mp.settle()
        after = _sample(mp, "basemap")
        assert mp.page.evaluate("() => window.__notReloaded === true"), "the page reloaded"
        # the picture is the inverse of the old one (lossy tiles: a few grey levels off)
        both = shown & (after[..., 3] > 250)
        assert both.sum() > 0.99 * shown.sum(), "the new basemap does not cover the old one"
        diff = np.abs(_grey(after) - (255.0 - _grey(before)))[both]
        assert np.median(diff) < 12, f"median |after - inverse(before)| = {np.median(diff)}"
        assert np.corrcoef(_grey(before)[both], _grey(after)[both])[0, 1] < -0.9
        assert any(_build_of(p) == new for p in seen)

        # from now on only the new build is asked for, at any zoom
        seen.clear()
        for percent in (400, 25):
            mp.set_view(site["xy"], percent)
            mp.settle()
        assert {_build_of(p) for p in seen} <= {new}
        rows = mp.page.locator(f"#layers li[data-layer='{BASEMAP}']")
        assert rows.count() == 1
        assert not mp.errors, mp.errors
    finally:
        ctx.close()


def test_rebuilt_mosaic_shows_live(browser: Any, site: dict[str, Any]) -> None:
    root, base, point = site["root"], site["base"], site["point"]
    layer = f"mosaic-{point}"
    ctx, mp, seen = _open(browser, base, f"/tiles/{layer}/")
    try:
        mp.set_view(site["xy"], 300)
        mp.settle(300)
        _wait_until(mp, lambda: bool(seen), "the mosaic's tiles")
        mp.settle(300)
        old = {_build_of(p) for p in seen}
        assert len(old) == 1
        before = _screen(mp, "rebuild-mosaic-before")
        # the pixels of this mosaic's disc, 8 m around the location (screen pixels; the
        # fixture's mosaics around it and the traverse over it do not change)
        px, py = mp.js("rm.map.getPixelFromCoordinate(arg)", site["xy"])
        radius = 8.0 / mp.js("rm.view.getResolution()")
        rows, cols = np.mgrid[0:before.shape[0], 0:before.shape[1]]
        disc = np.hypot(cols - px, rows - py) < radius
        assert disc.sum() > 5000 and before[disc].std() > 20, "no mosaic picture to compare"

        _write_cloud(site["clouds"] / f"cloud_p{point}.npz", inverted=True)
        _rovermap(root, "navcam", "add", str(site["clouds"]), "--point-by-name", "--force",
                  "--workers", "0", "--no-progress")
        mos = next(m for m in mp.js("rm.api.getMosaics()") if m["point"] == point)
        new = mos["info"]["build"]
        assert {new} != old

        mp.page.wait_for_function(
            """([point, build]) => {
              const m = window.rovermap.mosaics.byPoint.get(point);
              return !!m && m.entry.tile_url.includes(`/${build}/`);
            }""", arg=[point, new], timeout=30000)
        _wait_until(mp, lambda: any(_build_of(p) == new for p in seen),
                    "the new build's tiles")
        mp.settle(500)
        after = _screen(mp, "rebuild-mosaic-after")
        assert mp.page.evaluate("() => window.__notReloaded === true"), "the page reloaded"
        # the inverse of the old picture, but where the traverse and the labels are drawn over
        close = np.abs(after[disc] - (255.0 - before[disc])) < 25
        assert close.mean() > 0.8, f"only {close.mean():.0%} of the mosaic is inverted"
        r = np.corrcoef(before[disc], after[disc])[0, 1]
        assert r < -0.5, f"the mosaic is not the inverted one (correlation {r:.2f})"

        seen.clear()
        mp.set_view([site["xy"][0] + 3.0, site["xy"][1]], 600)
        mp.settle(300)
        assert {_build_of(p) for p in seen} <= {new}
        assert not mp.errors, mp.errors
    finally:
        ctx.close()
