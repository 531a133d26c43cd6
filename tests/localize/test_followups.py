"""Issue 13 follow-ups: the proposals counter, rotations in /api/traverse, headings in
`rovermap history`, `rovermap dem export` following the corrected heading."""

from __future__ import annotations

import json

import httpx
import numpy as np
import pytest
import rasterio
from click.testing import CliRunner

from rovermap import corrections
from rovermap.cli import main
from rovermap.errors import ConflictError
from rovermap.localize import run
from rovermap.localize.grid import rotate_dem
from rovermap.navcam.products import write_dem_tif
from rovermap.project import Project
from tests.conftest import running_server

from .conftest import Site


def _prop(point: int, x: float = 1.0) -> dict[str, object]:
    return {"point": point, "x": x, "y": 2.0, "heading_deg": 95.0, "confidence": 0.95,
            "confident": True}


def test_every_proposal_change_bumps_the_counter(fresh_site: Site) -> None:
    p = Project(fresh_site.root)
    try:
        assert run.proposals_version(p) == 0
        run.store(p, _prop(1))
        run.store(p, _prop(2))
        assert run.proposals_version(p) == 2
        before = p.versions()
        run.accept(p, 1, user="ana")
        assert run.proposals_version(p) == 3
        assert p.versions()["version"] == before["version"] + 1
        run.reject(p, 2)
        assert run.proposals_version(p) == 4
        with pytest.raises(Exception, match="already rejected"):
            run.reject(p, 2)
        assert run.proposals_version(p) == 4  # a refused change bumps nothing
    finally:
        p.close()


def test_accept_is_one_transaction(fresh_site: Site, monkeypatch: pytest.MonkeyPatch) -> None:
    """The move and the proposal's closing commit together: a stale accept changes neither,
    and a proposal replaced or closed between reading and writing is a conflict."""
    p = Project(fresh_site.root)
    try:
        run.store(p, _prop(1))
        base = corrections.state(p).version
        corrections.move(p, 1, (5.0, 5.0), user="bo", base_version=None)
        with pytest.raises(ConflictError):  # location 1 changed since `base`
            run.accept(p, 1, user="ana", base_version=base)
        assert run.proposals(p)[0]["status"] == "open"
        before = p.versions()
        real = run._proposal_row

        def stale_read(project: Project, point: int) -> object:
            row = real(project, point)
            run.store(project, _prop(point, x=3.0))  # re-localized meanwhile
            return row

        with monkeypatch.context() as m:
            m.setattr(run, "_proposal_row", stale_read)
            with pytest.raises(ConflictError, match="changed meanwhile"):
                run.accept(p, 1, user="ana")
        after = p.versions()
        assert after["version"] == before["version"]  # no move written
        assert run.proposals(p)[0]["status"] == "open" and run.proposals(p)[0]["x"] == 3.0
        ev = run.accept(p, 1, user="ana")
        assert ev.to_xy == (3.0, 2.0) and run.proposals(p)[0]["status"] == "accepted"
    finally:
        p.close()


@pytest.mark.slow
def test_rotations_and_history_show_the_heading(fresh_site: Site) -> None:
    p = Project(fresh_site.root)
    try:
        run.store(p, _prop(1, x=-27.0))
        run.accept(p, 1, user="ana")  # reported heading 90: rotation +5
        corrections.move(p, 2, (0.5, 0.5), user="bo", base_version=None)  # no heading
    finally:
        p.close()
    with running_server(fresh_site.root) as url:
        t = httpx.get(f"{url}/api/traverse").json()
        assert t["mosaic_rotations"] == {"1": 5.0}
        site = httpx.get(f"{url}/api/site").json()
        assert site["proposals_version"] == 2
        props = httpx.get(f"{url}/api/proposals").json()
        assert props["proposals_version"] == 2
        h = httpx.get(f"{url}/api/history").json()
        first = next(e for e in h if e["point"] == 1)
        assert first["auto"] and first["heading_deg"] == 95.0 and first["user"] == "ana"
    r = CliRunner().invoke(main, ["--data", str(fresh_site.root), "history"])
    assert r.exit_code == 0, r.output
    lines = {ln.split()[0]: ln for ln in r.output.splitlines()}
    assert "heading 95.0°" in lines["1"] and "[auto]" in lines["1"]
    assert "heading" not in lines["2"] and "[auto]" not in lines["2"]
    r = CliRunner().invoke(main, ["--data", str(fresh_site.root), "history", "--json"])
    rows = json.loads(r.output)
    assert [(e["heading_deg"], e["auto"]) for e in rows] == [(95.0, True), (None, False)]


def test_a_drag_keeps_the_heading_of_an_accepted_proposal(fresh_site: Site) -> None:
    """``POST /api/corrections`` without ``heading_deg`` (what the page sends on a drag) keeps
    the heading the location's anchor has and stores it; an explicit null drops it."""
    p = Project(fresh_site.root)
    try:
        run.store(p, _prop(1, x=-27.0))
        run.accept(p, 1, user="ana")  # reported heading 90, proposed 95: rotation +5
    finally:
        p.close()
    with running_server(fresh_site.root) as url:
        c = httpx.Client(base_url=url, headers={"Origin": url})

        def drag(x: float, **extra: object) -> dict[str, object]:
            base = c.get("/api/traverse").json()["version"]
            r = c.post("/api/corrections", json={"point": 1, "x": x, "y": 2.0,
                                                 "base_version": base, **extra})
            assert r.status_code == 200, r.text
            ev: dict[str, object] = r.json()["event"]
            return ev

        assert drag(-26.0)["heading_deg"] == 95.0  # kept, and written in the log
        assert c.get("/api/traverse").json()["mosaic_rotations"] == {"1": 5.0}
        assert drag(-25.0, heading_deg=100.0)["heading_deg"] == 100.0  # a new one
        assert drag(-24.0)["heading_deg"] == 100.0
        assert drag(-23.0, heading_deg=None)["heading_deg"] is None  # dropped on purpose
        assert c.get("/api/traverse").json()["mosaic_rotations"] == {}
        assert drag(-22.0)["heading_deg"] is None  # nothing to keep
        assert c.post("/api/undo", json={"base_version": c.get("/api/traverse").json()[
            "version"]}).status_code == 200
        assert c.post("/api/undo", json={"base_version": c.get("/api/traverse").json()[
            "version"]}).status_code == 200  # back to the move with heading 100
        assert drag(-21.0)["heading_deg"] == 100.0


def test_dem_export_follows_the_corrected_heading(fresh_site: Site, tmp_path) -> None:
    p = Project(fresh_site.root)
    try:
        site = p.require_site()
        n = 60
        yy = np.mgrid[0:n, 0:n][0]
        z = (n - yy).astype(np.float32) * 0.01  # higher to the north
        z[:5, :5] = np.nan
        x0, y0 = (float(v) for v in fresh_site.reported_xy[2])
        write_dem_tif(fresh_site.root / "navcam" / "2" / "dem.tif", z, site, x0, y0,
                      cell_m=30.0 / n)
        out = tmp_path / "plain.tif"
        r = CliRunner().invoke(main, ["--data", str(fresh_site.root), "dem", "export", "2",
                                      "-o", str(out)])
        assert r.exit_code == 0, r.output
        assert "re-gridded" not in r.output
        with rasterio.open(out) as ds:
            plain = ds.read(1, masked=True).filled(np.nan)
        assert np.allclose(plain, z, equal_nan=True)
        # a correction turning the rover 90 degrees clockwise (reported 90, now 180)
        corrections.move(p, 2, (x0, y0), user="ana", base_version=None, heading_deg=180.0)
    finally:
        p.close()
    out = tmp_path / "turned.tif"
    r = CliRunner().invoke(main, ["--data", str(fresh_site.root), "dem", "export", "2",
                                  "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "re-gridded +90.00°" in r.output
    with rasterio.open(out) as ds:
        turned = ds.read(1, masked=True).filled(np.nan)
        assert ds.transform.b == 0 and ds.transform.d == 0  # north-up, no rotation terms
    assert np.allclose(turned, rotate_dem(z, 90.0), equal_nan=True)
    # north on the DEM now points east: heights grow eastward; the no-data corner moved
    # from the north-west to the north-east
    assert np.nanmean(turned[:, -10:]) > np.nanmean(turned[:, :10])
    assert np.isnan(turned[0, -1]) and np.isfinite(turned[0, 0])


def test_rotate_dem_round_trip() -> None:
    rng = np.random.default_rng(1)
    from scipy import ndimage

    z = ndimage.gaussian_filter(rng.random((80, 80)), 4)
    back = rotate_dem(rotate_dem(z, 7.0), -7.0)
    inner = np.s_[20:60, 20:60]
    assert np.nanmax(np.abs(back[inner] - z[inner])) < 0.01 * np.ptp(z)
    assert np.allclose(rotate_dem(z, 0.0), z.astype(np.float32))
