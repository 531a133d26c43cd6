"""The project repository: schema versions and migrations, foreign keys, change counters."""

from __future__ import annotations

import sqlite3
import threading
from pathlib import Path

import pytest

from rovermap import corrections
from rovermap.errors import ConflictError, InputError, NotFoundError
from rovermap.project import DB_NAME, SCHEMA, SCHEMA_VERSION, Project
from tests.conftest import make_project
from tests.pgtest import BACKENDS, backend_env


def _v1_database(root: Path) -> None:
    """A project database as sessions 1-3 wrote it (no user_version, no foreign keys)."""
    root.mkdir(parents=True)
    db = sqlite3.connect(root / DB_NAME)
    db.executescript(SCHEMA)
    db.execute("INSERT INTO layers VALUES ('base', 'Base', 'image', 0, 1, 1.0, NULL, '{}')")
    db.execute("INSERT INTO mosaics VALUES (7, 'mosaic-7', 'navcam/7/dem.tif', '{\"a\": 1}', 0)")
    db.execute("INSERT INTO events (user, kind, point, to_x, to_y) "
               "VALUES ('ann', 'move', 3, 1.0, 2.0)")
    db.execute("INSERT INTO meta VALUES ('mosaics_version', '4')")
    db.commit()
    db.close()


def test_an_old_database_is_upgraded_in_place(tmp_path):
    root = tmp_path / "old"
    _v1_database(root)
    p = Project(root, create=False)
    assert p.schema_version == SCHEMA_VERSION
    ev = corrections.events(p)
    assert [(e.user, e.point, e.to_xy, e.heading_deg, e.auto) for e in ev] == \
        [("ann", 3, (1.0, 2.0), None, False)]
    assert [m["layer_id"] for m in p.mosaics()] == ["mosaic-7"]
    assert {lay["id"]: lay["kind"] for lay in p.layers()} == {"base": "image",
                                                              "mosaic-7": "mosaic"}
    cols = {r[1] for r in p.db.execute("PRAGMA table_info(proposals)")}
    assert cols == {"point", "x", "y", "heading_deg", "confidence", "confident", "status",
                    "created"}
    p.close()
    # Opening again is a no-op; the upgrade ran once.
    again = Project(root, create=False)
    assert again.schema_version == SCHEMA_VERSION
    assert again.versions()["mosaics_version"] == 4


def test_a_newer_database_is_refused(tmp_path):
    p = make_project(tmp_path / "site")
    p.db.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    p.close()
    with pytest.raises(InputError, match="newer than this rovermap"):
        Project(tmp_path / "site")


@pytest.mark.parametrize("backend", BACKENDS)
def test_removing_a_layer_removes_its_mosaic(tmp_path, backend):
    with backend_env(backend):
        _remove_layer(tmp_path)


def _remove_layer(tmp_path: Path) -> None:
    import psycopg

    p = make_project(tmp_path / "site")
    p.add_mosaic(5, "mosaic-5", "navcam/5/dem.tif", {"kind": "mosaic"})
    v = p.versions()
    p.remove_layer("mosaic-5")
    assert p.mosaics() == []
    after = p.versions()
    assert after["mosaics_version"] == v["mosaics_version"] + 1
    assert after["layers_version"] == v["layers_version"] + 1
    with pytest.raises((sqlite3.IntegrityError, psycopg.IntegrityError)):
        p.db.execute("INSERT INTO mosaics (point, layer_id, dem_path) VALUES (1, 'nope', 'x')")


def test_replacing_a_layer_keeps_its_mosaic(tmp_path):
    p = make_project(tmp_path / "site")
    p.add_mosaic(5, "mosaic-5", "navcam/5/dem.tif", {"kind": "mosaic"})
    p.add_mosaic(5, "mosaic-5", "navcam/5/dem.tif", {"kind": "mosaic", "build": 2})
    assert [m["info"] for m in p.mosaics()] == [{"kind": "mosaic", "build": 2}]


def test_a_failed_change_bumps_no_version(tmp_path):
    p = make_project(tmp_path / "site")
    before = p.versions()
    with pytest.raises(NotFoundError):
        p.set_mosaic_order(99, "front")
    with pytest.raises(NotFoundError):
        p.update_layer("nope", opacity=0.5)
    assert p.versions() == before


@pytest.mark.parametrize("backend", BACKENDS)
def test_concurrent_bumps_are_never_lost(tmp_path, backend):
    with backend_env(backend):
        _concurrent_bumps(tmp_path)


def _concurrent_bumps(tmp_path: Path) -> None:
    root = tmp_path / "site"
    p = make_project(root)
    p.add_mosaic(5, "mosaic-5", "navcam/5/dem.tif", {})
    start = p.versions()["mosaics_version"]

    def work() -> None:
        q = Project(root)
        for i in range(20):
            q.set_mosaic_order(5, "front" if i % 2 else "back")
        q.close()

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert p.versions()["mosaics_version"] == start + 80


@pytest.mark.parametrize("backend", BACKENDS)
def test_concurrent_edits_on_one_version_one_wins(tmp_path, backend):
    """Writers racing on the same base version: exactly one is accepted each round."""
    with backend_env(backend):
        root = tmp_path / "site"
        make_project(root).close()
        wins: list[int] = []
        conflicts: list[int] = []

        def work(k: int) -> None:
            q = Project(root)
            for i in range(10):
                v = corrections.version(q)
                try:
                    e = corrections.move(q, (k * 10 + i) % 200, (float(k), float(i)),
                                         user=f"w{k}", base_version=v)
                    wins.append(e.id)
                except ConflictError:
                    conflicts.append(v)
            q.close()

        threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        p = Project(root)
        assert sorted(wins) == [e.id for e in corrections.events(p)]
        assert len(wins) + len(conflicts) == 40


@pytest.mark.parametrize("backend", BACKENDS)
def test_move_records_heading_and_auto(tmp_path, backend):
    with backend_env(backend):
        _move_heading(tmp_path)


def _move_heading(tmp_path: Path) -> None:
    p = make_project(tmp_path / "site")
    e = corrections.move(p, 9, (1.0, 2.0), user="loc", base_version=0, heading_deg=-90.0,
                         auto=True)
    assert (e.heading_deg, e.auto) == (270.0, True)
    assert corrections.events(p)[-1] == e
    assert corrections.history(p)[-1]["heading_deg"] == 270.0
    with pytest.raises(InputError, match="control character"):
        corrections.move(p, 9, (1.0, 2.0), user="ann\nbob", base_version=None)
    with pytest.raises(InputError, match="heading"):
        corrections.move(p, 9, (1.0, 2.0), user="a", base_version=None, heading_deg=float("nan"))


def test_kept_versions_see_every_commit(tmp_path):
    """Project.versions keeps its last answer per connection (PRAGMA data_version): a commit
    by this connection, by another thread's and by another process's is seen at once."""
    import subprocess
    import sys

    root = tmp_path / "site"
    p = make_project(root)
    v0 = p.versions()
    assert p.versions() == v0  # kept
    p.add_mosaic(5, "mosaic-5", "navcam/5/dem.tif", {})  # this thread's connection
    v1 = p.versions()
    assert v1["mosaics_version"] == v0["mosaics_version"] + 1

    t = threading.Thread(target=corrections.move, args=(p, 3, (1.0, 2.0)), kwargs={
        "user": "ann", "base_version": v1["version"]})
    t.start()
    t.join()  # another connection of this process
    v2 = p.versions()
    assert v2["version"] == v1["version"] + 1

    subprocess.run([sys.executable, "-c", (
        "import sys; from pathlib import Path; from rovermap.project import Project; "
        "Project(Path(sys.argv[1]), create=False).set_mosaic_order(5, 'front')"), str(root)],
        check=True)
    v3 = p.versions()
    assert v3["mosaics_version"] == v2["mosaics_version"] + 1
    v3["version"] = -1  # a caller's copy: the kept answer is not changed through it
    assert p.versions()["version"] == v2["version"]
