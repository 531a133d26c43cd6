"""PostgreSQL for a team: `rovermap db copy`, and several servers sharing one state."""

from __future__ import annotations

import json
import threading

import httpx
import pytest
from click.testing import CliRunner

from rovermap import corrections
from rovermap.cli import main
from rovermap.db import accounts
from rovermap.project import DB_URL_FILE, Project
from tests.conftest import make_project, running_server
from tests.pgtest import pg_url


@pytest.fixture
def pg():
    with pg_url() as url:
        yield url


def test_db_copy_moves_a_project_and_switches_to_it(tmp_path, pg, monkeypatch):
    monkeypatch.delenv("ROVERMAP_DB", raising=False)
    root = tmp_path / "site"
    p = make_project(root)
    p.add_layer("base", "Base", "image", {"kind": "image"})
    p.add_mosaic(9, "mosaic-9", "navcam/9/dem.tif", {"kind": "mosaic"})
    e = corrections.move(p, 9, (1.0, 2.0), user="ann", base_version=0, heading_deg=45.0)
    accounts.add_user(p, "ann", "admin", "a good password")
    before = (p.versions(), corrections.events(p), p.mosaics(), p.layers())
    p.close()

    res = CliRunner().invoke(main, ["--data", str(root), "db", "copy", "--to", pg])
    assert res.exit_code == 0, res.output
    assert "events 1" in res.stdout
    assert (root / DB_URL_FILE).stat().st_mode & 0o077 == 0

    q = Project(root, create=False)
    assert q.backend == "postgresql"
    assert (q.versions(), corrections.events(q), q.mosaics(), q.layers()) == before
    assert accounts.verify(q, "ann", "a good password") is not None
    e2 = corrections.move(q, 19, (3.0, 4.0), user="ann", base_version=e.id)
    assert e2.id == e.id + 1
    q.close()

    again = CliRunner().invoke(main, ["--data", str(root), "db", "copy", "--to", pg])
    assert again.exit_code == 1 and "--replace" in again.stderr


def test_two_servers_share_one_state_and_stream(tmp_path, pg, monkeypatch):
    """A correction made through one server reaches the SSE clients of the other at once
    (LISTEN/NOTIFY), and each server sees the other's edits (one log, one version)."""
    monkeypatch.setenv("ROVERMAP_DB", pg)
    root_a, root_b = tmp_path / "a" / "site", tmp_path / "b" / "site"
    make_project(root_a).close()
    Project(root_b).close()  # another folder (another host), the same database
    with running_server(root_a) as a, running_server(root_b) as b:
        got: list[dict] = []
        ready = threading.Event()
        done = threading.Event()

        def listen() -> None:
            with httpx.stream("GET", f"{a}/api/stream", timeout=20) as r:
                for line in r.iter_lines():
                    if line.startswith("data:"):
                        got.append(json.loads(line[5:]))
                        ready.set()
                        if "event" in got[-1]:
                            done.set()
                            return

        threading.Thread(target=listen, daemon=True).start()
        assert ready.wait(20)
        base = httpx.get(f"{b}/api/traverse").json()["version"]
        r = httpx.post(f"{b}/api/corrections", headers={"Origin": b},
                       json={"point": 9, "x": 1.0, "y": 2.0, "base_version": base})
        assert r.status_code == 200, r.text
        assert done.wait(20), "server A's stream never told of server B's correction"
        assert got[-1]["event"]["id"] == r.json()["version"]
        stale = httpx.post(f"{a}/api/corrections", headers={"Origin": a},
                           json={"point": 9, "x": 5.0, "y": 5.0, "base_version": base})
        assert stale.status_code == 409
        assert httpx.get(f"{a}/api/traverse").json()["anchors"]["9"] == [1.0, 2.0]


def test_a_thread_s_connection_goes_back_to_the_pool(tmp_path, pg):
    """A server thread that ends hands its connection to the next thread (no new backend
    per thread); one that ended mid-transaction does not; warm() opens idle ones ahead."""
    p = Project(tmp_path / "site", create=True, db=pg)
    pids: list[int] = []

    def use(mid_transaction: bool = False) -> None:
        pids.append(int(p.db.execute("SELECT pg_backend_pid()").fetchone()[0]))
        if mid_transaction:
            p.db.raw.execute("BEGIN")

    for mid in (False, False, True, False):
        t = threading.Thread(target=use, args=(mid,))
        t.start()
        t.join()
    assert pids[0] == pids[1] == pids[2]  # reused
    assert pids[3] != pids[2]  # the one left in a transaction was closed, not reused
    p.warm(3)
    assert len(p.pg_pool()._idle) == 3
    p.close()
    assert p.pg_pool()._idle == []
