"""The corrections log: replay, undo/redo/restore, conflicts, validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rovermap import corrections
from rovermap.errors import ConflictError, InputError, NotFoundError
from rovermap.fabric import stretch
from rovermap.models import Correction
from rovermap.project import Project
from tests.conftest import make_project
from tests.pgtest import BACKENDS, backend_env


@pytest.fixture(params=BACKENDS)
def project(request, tmp_path):
    """The project of ``tests.conftest``, on each backend (SQLite file, PostgreSQL)."""
    with backend_env(request.param):
        p = make_project(tmp_path / "site")
        yield p
        p.close()


def test_move_undo_redo_restore(project):
    v = corrections.version(project)
    assert v == 0
    e1 = corrections.append(project, "move", user="ann", base_version=0, point=9, to=(1.0, 2.0))
    e2 = corrections.append(project, "move", user="bob", base_version=e1.id, point=19,
                            to=(30.0, 4.0))
    assert corrections.state(project).anchors == {9: (1.0, 2.0), 19: (30.0, 4.0)}
    corrections.append(project, "undo", user="bob", base_version=e2.id)
    assert corrections.state(project).anchors == {9: (1.0, 2.0)}
    corrections.append(project, "redo", user="bob", base_version=corrections.version(project))
    assert corrections.state(project).anchors == {9: (1.0, 2.0), 19: (30.0, 4.0)}
    corrections.append(project, "restore", user="ann", base_version=None, target=e1.id)
    assert corrections.state(project).anchors == {9: (1.0, 2.0)}
    corrections.append(project, "undo", user="ann", base_version=None)  # undo the restore
    assert corrections.state(project).anchors == {9: (1.0, 2.0), 19: (30.0, 4.0)}
    corrections.append(project, "restore", user="ann", base_version=None, target=0)
    assert corrections.state(project).anchors == {}
    kinds = [e["kind"] for e in corrections.history(project)]
    assert kinds == ["move", "move", "undo", "redo", "restore", "undo", "restore"]
    # The log records where the location was before each move.
    assert corrections.history(project, 19)[0]["from"] is not None


def test_move_records_current_position_and_new_edit_clears_redo(project):
    trav = project.traverse()
    e = corrections.append(project, "move", user="a", base_version=0, point=9, to=(5.0, 5.0))
    assert e.from_xy == pytest.approx(tuple(trav.xy[9]))
    corrections.append(project, "undo", user="a", base_version=None)
    corrections.append(project, "move", user="a", base_version=None, point=19, to=(9.0, 9.0))
    with pytest.raises(InputError, match="nothing to redo"):
        corrections.append(project, "redo", user="a", base_version=None)


def test_stale_base_version_is_refused_and_changes_nothing(project):
    """A move of a location changed since the edit's base version is refused, naming the
    version that changed it; nothing changes."""
    corrections.append(project, "move", user="a", base_version=0, point=9, to=(1.0, 2.0))
    with pytest.raises(ConflictError, match=r"location 9 .*at version 1") as info:
        corrections.append(project, "move", user="b", base_version=0, point=9, to=(3.0, 3.0))
    assert info.value.current_version == 1
    with pytest.raises(ConflictError):
        corrections.append(project, "reset", user="b", base_version=0, point=9)
    assert corrections.state(project).anchors == {9: (1.0, 2.0)}
    assert corrections.version(project) == 1


def test_edits_of_other_locations_do_not_make_a_move_stale(project):
    e1 = corrections.append(project, "move", user="a", base_version=0, point=9, to=(1.0, 2.0))
    # b saw version 0; a's move of 9 does not touch 19
    e2 = corrections.append(project, "move", user="b", base_version=0, point=19, to=(3.0, 3.0))
    e3 = corrections.append(project, "reset", user="b", base_version=e2.id, point=19)
    assert corrections.state(project).anchors == {9: (1.0, 2.0)}
    # a third editor still on version 0 may move 29, but not 9 nor 19 (changed since 0)
    corrections.append(project, "move", user="c", base_version=0, point=29, to=(5.0, 5.0))
    for point in (9, 19):
        with pytest.raises(ConflictError):
            corrections.append(project, "move", user="c", base_version=0, point=point,
                               to=(0.0, 0.0))
    with pytest.raises(ConflictError, match=f"at version {e3.id}"):
        corrections.append(project, "move", user="c", base_version=e2.id, point=19,
                           to=(0.0, 0.0))
    corrections.append(project, "move", user="c", base_version=e1.id, point=9, to=(6.0, 6.0))
    assert corrections.state(project).anchors == {9: (6.0, 6.0), 29: (5.0, 5.0)}


def test_undo_redo_and_restore_make_the_locations_they_touch_stale(project):
    e1 = corrections.append(project, "move", user="a", base_version=0, point=9, to=(1.0, 2.0))
    e2 = corrections.append(project, "move", user="a", base_version=e1.id, point=19,
                            to=(3.0, 3.0))
    u = corrections.append(project, "undo", user="a", base_version=e2.id)  # touches 19
    corrections.append(project, "move", user="b", base_version=e2.id, point=9, to=(7.0, 7.0))
    with pytest.raises(ConflictError, match=f"at version {u.id}"):
        corrections.append(project, "move", user="b", base_version=e2.id, point=19,
                           to=(0.0, 0.0))
    v = corrections.version(project)
    r = corrections.append(project, "restore", user="a", base_version=v, target=e1.id)
    # the restore brought 9 back to (1, 2): a move of 9 based on before it is stale; 19 was
    # already as at e1 (not anchored), so the restore did not touch it
    assert corrections.state(project).changed[9] == r.id
    with pytest.raises(ConflictError):
        corrections.append(project, "move", user="b", base_version=v, point=9, to=(0.0, 0.0))
    corrections.append(project, "move", user="b", base_version=u.id, point=19, to=(4.0, 4.0))
    assert corrections.state(project).anchors == {9: (1.0, 2.0), 19: (4.0, 4.0)}


@pytest.mark.parametrize("kind", ["undo", "redo", "restore"])
def test_undo_redo_restore_need_the_current_version(project, kind):
    """Linear undo: an undo, redo or restore is refused unless based on the current version,
    even when the newer edits are of other locations."""
    e1 = corrections.append(project, "move", user="a", base_version=0, point=9, to=(1.0, 2.0))
    corrections.append(project, "undo", user="a", base_version=e1.id)
    corrections.append(project, "redo", user="a", base_version=e1.id + 1)
    v = corrections.version(project)
    corrections.append(project, "move", user="b", base_version=v, point=19, to=(3.0, 3.0))
    extra = {"target": 0} if kind == "restore" else {}
    before = corrections.state(project).anchors
    with pytest.raises(ConflictError, match="someone else") as info:
        corrections.append(project, kind, user="a", base_version=v, **extra)
    assert info.value.current_version == v + 1
    assert corrections.state(project).anchors == before
    with pytest.raises(ConflictError):  # a version from the future is no base either
        corrections.append(project, "move", user="a", base_version=v + 5, point=29,
                           to=(0.0, 0.0))


def test_servers_sharing_one_database_see_each_others_edits(project, tmp_path):
    """Two Project objects (two server processes) on one database: each one's cached state
    follows the other's commits, conflicts included, and equals a full replay."""
    other = Project(project.root, db=project.db_url or "sqlite")
    try:
        e1 = corrections.append(project, "move", user="a", base_version=0, point=9,
                                to=(1.0, 2.0))
        assert corrections.state(other).anchors == {9: (1.0, 2.0)}
        e2 = corrections.append(other, "move", user="b", base_version=e1.id, point=9,
                                to=(2.0, 2.0))
        with pytest.raises(ConflictError, match=f"at version {e2.id}"):
            corrections.append(project, "move", user="a", base_version=e1.id, point=9,
                               to=(3.0, 3.0))
        corrections.append(project, "restore", user="a", base_version=e2.id, target=0)
        corrections.append(other, "undo", user="b", base_version=e2.id + 1)
        corrections.append(project, "move", user="a", base_version=e2.id + 2, point=19,
                           to=(5.0, 5.0))
        for p in (project, other):
            full = corrections.replay(corrections.events(p))
            got = corrections.state(p)
            assert (got.anchors, got.changed, got.version) == (full.anchors, full.changed,
                                                               full.version)
            assert got.anchors == {9: (2.0, 2.0), 19: (5.0, 5.0)}
    finally:
        other.close()


def test_state_is_a_copy(project):
    corrections.append(project, "move", user="a", base_version=0, point=9, to=(1.0, 2.0))
    corrections.state(project).anchors.clear()
    assert corrections.state(project).anchors == {9: (1.0, 2.0)}


def test_restore_to_a_version_between_events(project):
    """A restore target that is no event id (ids may have gaps) brings back the state after
    the last event before it."""
    evs = [Correction(1, "", "a", "move", 5, None, (1.0, 2.0), None),
           Correction(4, "", "a", "move", 6, None, (3.0, 4.0), None),
           Correction(5, "", "a", "restore", None, None, None, 3),
           Correction(6, "", "a", "restore", None, None, None, 0)]
    assert corrections.replay(evs[:3]).anchors == {5: (1.0, 2.0)}
    assert corrections.replay(evs).anchors == {}


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"point": 10_000, "to": (0.0, 0.0)}, NotFoundError),
        ({"point": -1, "to": (0.0, 0.0)}, NotFoundError),
        ({"point": 3, "to": (float("nan"), 0.0)}, InputError),
        ({"point": 3, "to": (0.0, float("inf"))}, InputError),
        ({"point": 3, "to": ("a", 0.0)}, InputError),
        ({"point": 3, "to": None}, InputError),
    ],
)
def test_bad_moves_change_nothing(project, kwargs, error):
    with pytest.raises(error):
        corrections.append(project, "move", user="a", base_version=0, **kwargs)
    assert corrections.version(project) == 0


def test_current_positions_is_the_fabric_stretch(project):
    corrections.append(project, "move", user="a", base_version=0, point=49, to=(40.0, 20.0))
    pos, anchors = corrections.current_positions(project)
    np.testing.assert_array_equal(pos, stretch(project.traverse().xy, anchors))
    assert tuple(pos[49]) == (40.0, 20.0)


_ops = st.lists(
    st.one_of(
        st.tuples(st.just("move"), st.integers(0, 5), st.floats(-50, 50), st.floats(-50, 50)),
        st.tuples(st.just("undo")), st.tuples(st.just("redo")),
    ),
    max_size=30,
)


@settings(max_examples=200, deadline=None)
@given(_ops)
def test_replay_matches_an_editor_model(ops):
    """Undo/redo behave like a plain editor's two stacks of whole states."""
    events, states, redo = [], [{}], []
    for i, op in enumerate(ops, start=1):
        if op[0] == "move":
            new = dict(states[-1])
            new[op[1]] = (op[2], op[3])
            states.append(new)
            redo.clear()
            events.append(Correction(i, "", "u", "move", op[1], None, (op[2], op[3]), None))
        elif op[0] == "undo":
            if len(states) > 1:
                redo.append(states.pop())
            events.append(Correction(i, "", "u", "undo", None, None, None, None))
        else:
            if redo:
                states.append(redo.pop())
            events.append(Correction(i, "", "u", "redo", None, None, None, None))
        assert corrections.replay(events).anchors == states[-1]


def test_recorded_from_position_is_where_the_location_was_drawn(project):
    """The 'from' of a move is the location's position on the corrected path at that time."""
    corrections.append(project, "move", user="a", base_version=None, point=49, to=(60.0, 9.0))
    corrections.append(project, "move", user="a", base_version=None, point=149, to=(120.0, 40.0))
    for point in (20, 49, 99, 160, 199):
        pos, _ = corrections.current_positions(project)
        e = corrections.append(project, "move", user="a", base_version=None, point=point,
                               to=(1.0, 1.0))
        assert e.from_xy == pytest.approx(tuple(pos[point]), abs=1e-9)
        corrections.append(project, "undo", user="a", base_version=None)


def test_concurrent_editors_of_different_locations_never_conflict(project):
    """Three threads on each of two Project objects (two servers) correct their own locations,
    each based on its own last acknowledged version: the site's version moves all the time,
    yet no edit is refused, and every acknowledged one is in the log, in id order."""
    import threading

    other = Project(project.root, db=project.db_url or "sqlite")
    acked: list[tuple[int, int, tuple[float, float]]] = []
    errors: list[BaseException] = []
    lock = threading.Lock()

    def editor(k: int) -> None:
        p = (project, other)[k % 2]
        base = 0
        try:
            for i in range(12):
                point, to = 10 * k + i % 3, (float(k), float(i))
                e = corrections.append(p, "move", user=f"e{k}", base_version=base,
                                       point=point, to=to)
                base = e.id
                with lock:
                    acked.append((e.id, point, to))
        except BaseException as exc:  # reported below, in the test's thread
            errors.append(exc)
        finally:
            p.close()  # this thread's connection

    threads = [threading.Thread(target=editor, args=(k,)) for k in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    other.close()
    assert not errors, errors
    log = {e.id: e for e in corrections.events(project)}
    assert len(acked) == len(log) == 72
    for eid, point, to in acked:
        assert (log[eid].point, log[eid].to_xy) == (point, to)
    want = {10 * k + j: (float(k), float(9 + j)) for k in range(6) for j in range(3)}
    assert corrections.state(project).anchors == want
