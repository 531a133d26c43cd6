"""Localizing a project: proposals stored, accepted as automatic corrections, rejected."""

from __future__ import annotations

import numpy as np
import pytest

from rovermap import corrections
from rovermap.errors import InputError, NotFoundError
from rovermap.localize import run
from rovermap.project import Project

from .conftest import FLAT, Site


def _err(site: Site, p: dict[str, object]) -> float:
    i = int(p["point"])  # type: ignore[call-overload]
    return float(np.hypot(float(p["x"]) - site.true_xy[i, 0],  # type: ignore[arg-type]
                          float(p["y"]) - site.true_xy[i, 1]))  # type: ignore[arg-type]


def test_proposals_find_position_and_heading(fresh_site: Site) -> None:
    project = Project(fresh_site.root)
    props, failed = run.localize_points(project)
    assert not failed
    by = {p["point"]: p for p in props}
    assert sorted(by) == [1, 2, 4]
    for p in (1, 2):
        assert by[p]["confident"], by[p]
        assert _err(fresh_site, by[p]) < 0.1
        # the reported heading is 90; the mosaic was turned by err: the fix turns it back
        assert abs(by[p]["heading_deg"] - (90.0 - fresh_site.errors[p])) < 0.3
    assert not by[FLAT]["confident"]  # featureless ground: no confident match
    stored = {p["point"]: p for p in run.proposals(project)}
    assert stored[1]["status"] == "open" and stored[1]["from"] is not None
    assert stored[1]["x"] == pytest.approx(by[1]["x"])


def test_accept_makes_an_automatic_correction_with_heading(fresh_site: Site) -> None:
    project = Project(fresh_site.root)
    run.localize_points(project, [2])
    ev = run.accept(project, 2, user="ana")
    assert ev.kind == "move" and ev.auto and ev.user == "ana"
    pos, _anchors = corrections.current_positions(project)
    assert np.hypot(*(pos[2] - fresh_site.true_xy[2])) < 0.1
    rot = run.mosaic_rotations(project)
    assert rot[2] == pytest.approx(-fresh_site.errors[2], abs=0.3)
    assert run.proposals(project)[0]["status"] == "accepted"
    with pytest.raises(InputError):
        run.accept(project, 2, user="ana")  # already accepted
    # undo is an ordinary undo: the location and its rotation go back
    corrections.append(project, "undo", user="ana", base_version=None)
    assert 2 not in corrections.current_positions(project)[1]
    assert 2 not in run.mosaic_rotations(project)


def test_reject_and_resume(fresh_site: Site) -> None:
    project = Project(fresh_site.root)
    run.localize_points(project, [1])
    run.reject(project, 1)
    assert run.proposals(project, status="rejected")[0]["point"] == 1
    with pytest.raises(NotFoundError):
        run.accept(project, 2, user="x")  # no proposal yet
    props, _ = run.localize_points(project, force=False)  # resumes: 1 is done
    assert sorted(p["point"] for p in props) == [2, 4]


def test_accept_above_anchors_the_traverse(fresh_site: Site) -> None:
    project = Project(fresh_site.root)
    props, _ = run.localize_points(project, accept_above=0.9, user="bot")
    assert {p["point"] for p in props if p.get("accepted")} == {1, 2}
    _pos, anchors = corrections.current_positions(project)
    assert set(anchors) == {1, 2}
    ev = corrections.events(project)
    assert all(e.auto and e.user == "bot" for e in ev)


def test_unknown_location(site: Site) -> None:
    with pytest.raises(NotFoundError):
        run.localize_points(Project(site.root), [3])  # no mosaic there


def test_search_radius_grows_with_drift() -> None:
    xy = np.column_stack([np.arange(0.0, 1001.0), np.zeros(1001)])
    r = run.search_radii(xy, [], [10, 100, 1000])
    assert r == {10: 10.0, 100: 15.0, 1000: 60.0}
