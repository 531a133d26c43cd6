"""The change stream carries ``proposals_version`` (issue 13 follow-up): in every event's data
and ``id:``, replayed correctly after ``Last-Event-ID`` (also from an id of the four counters
before it), live when another process stores a proposal."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import httpx
import pytest

from rovermap import corrections
from rovermap.localize import run
from rovermap.project import Project
from tests.conftest import make_project, running_server

Event = tuple[str, str, dict]  # (id, event, data)


def _read(url: str, n: int, headers: dict[str, str], out: list[Event],
          ready: threading.Event) -> None:
    with httpx.stream("GET", f"{url}/api/stream", headers=headers, timeout=10) as r:
        ready.set()
        eid = kind = ""
        for line in r.iter_lines():
            if line.startswith("id:"):
                eid = line[3:].strip()
            elif line.startswith("event:"):
                kind = line[6:].strip()
            elif line.startswith("data:"):
                out.append((eid, kind, json.loads(line[5:])))
                if len(out) >= n:
                    return


def _listen(url: str, n: int, headers: dict[str, str]) -> tuple[threading.Thread, list[Event]]:
    got: list[Event] = []
    ready = threading.Event()
    t = threading.Thread(target=_read, args=(url, n, headers, got, ready), daemon=True)
    t.start()
    assert ready.wait(10)
    return t, got


def _store(root: Path, point: int) -> None:
    """A proposal stored by another process (the CLI, a batch worker)."""
    p = Project(root)
    try:
        run.store(p, {"point": point, "x": 1.0, "y": 2.0, "heading_deg": None,
                      "confidence": 0.5, "confident": False})
    finally:
        p.close()


@pytest.mark.slow
def test_proposals_version_in_the_stream_and_its_replay(tmp_path: Path) -> None:
    root = tmp_path / "site"
    make_project(root).close()
    with running_server(root) as url:
        t, hello = _listen(url, 1, {})
        t.join(10)
        first_id, kind, data = hello[0]
        assert kind == "version" and data["proposals_version"] == 0
        assert first_id.split(".") == [str(data[k]) for k in (
            "version", "traverse_version", "mosaics_version", "layers_version",
            "proposals_version")]
        assert httpx.get(f"{url}/api/site").json()["proposals_version"] == 0
        # while nobody listens: a proposal, a correction, another proposal
        _store(root, 9)
        p = Project(root)
        try:
            ev = corrections.move(p, 19, (3.0, 4.0), user="ana", base_version=None)
        finally:
            p.close()
        _store(root, 19)
        t, got = _listen(url, 2, {"Last-Event-ID": first_id})
        t.join(10)
        assert [k for _, k, _ in got] == ["correction", "version"]
        assert got[0][2]["event"]["id"] == ev.id
        assert got[1][2]["proposals_version"] == 2
        last_id = got[1][0]
        assert last_id.split(".")[-1] == "2"
        # the correction already carries the newest counters (its data too): a page that
        # only saw it knows the proposals changed
        assert got[0][2]["proposals_version"] == 2
        # an id of four counters (a page from before proposals_version) still replays
        old = ".".join(first_id.split(".")[:4])
        t, got = _listen(url, 2, {"Last-Event-ID": old})
        t.join(10)
        assert [k for _, k, _ in got] == ["correction", "version"]
        assert got[1][2]["proposals_version"] == 2
        # up to date: nothing replayed; a live proposal change arrives as a version event
        t, got = _listen(url, 1, {"Last-Event-ID": last_id})
        _store(root, 29)
        t.join(10)
        assert len(got) == 1
        eid, kind, data = got[0]
        assert kind == "version" and data["proposals_version"] == 3
        assert eid.split(".")[-1] == "3" and data["version"] == ev.id
