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
    corrections.append(project, "move", user="a", base_version=0, point=9, to=(1.0, 2.0))
    with pytest.raises(ConflictError) as info:
        corrections.append(project, "move", user="b", base_version=0, point=19, to=(3.0, 3.0))
    assert info.value.current_version == 1
    assert corrections.state(project).anchors == {9: (1.0, 2.0)}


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
