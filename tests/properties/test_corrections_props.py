"""Per-location staleness of the corrections log, for any interleaving of several clients.

Several clients edit one site, each based on a version it saw (the current one or up to three
behind, as a client that has not yet heard of the newest edits); half of them go through
a second :class:`Project` on the same database (a second server process, with its own cached
state).  The model is independent of :mod:`rovermap.corrections`: whole anchor states, an
editor's undo and redo stacks of states, and the history of states after each accepted event.
Every move gets a position no earlier event had, so "the event changed P" is "P's anchor
differs before and after it".

Checked for every edit: a move or reset of P is accepted exactly when no accepted event after
its base version changed P (and P has an anchor, for a reset); an undo, redo or restore
exactly when based on the current version (and there is something to undo/redo).  At the
end, each server's state and a full replay of the log equal the model's: the accepted edits
applied in order; and the move each anchor comes from (:func:`corrections.effective_moves`,
the mosaics' rotations) is the one that put it there.
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tests.conftest import make_project
from tests.pgtest import BACKENDS, backend_env

from rovermap import corrections
from rovermap.errors import ConflictError, InputError
from rovermap.project import Project

N_POINTS = 3
CLIENTS = 3
Anchors = dict[int, tuple[float, float]]

Op = tuple[str, int, int, int, float]
"""(kind, client, lag: how many versions behind the client's base is, location of a move or
reset, restore target as a fraction of the version)"""
_op = st.tuples(st.sampled_from(["move", "reset", "undo", "redo", "restore"]),
                st.integers(0, CLIENTS - 1), st.integers(0, 3), st.integers(0, N_POINTS - 1),
                st.floats(0, 1))


class Model:
    """The site as an editor with whole states: what the log must do."""

    def __init__(self) -> None:
        self.states: list[Anchors] = [{}]  # undo stack of whole states; [-1] is current
        self.redo: list[Anchors] = []
        self.after: list[tuple[int, Anchors]] = [(0, {})]  # (event id, anchors after it)

    @property
    def now(self) -> Anchors:
        return self.states[-1]

    @property
    def version(self) -> int:
        return self.after[-1][0]

    def changed_since(self, point: int, base: int) -> bool:
        return any(a.get(point) != b.get(point)
                   for (_, a), (i, b) in zip(self.after, self.after[1:], strict=False)
                   if i > base)

    def at(self, target: int) -> Anchors:
        return next(a for i, a in reversed(self.after) if i <= target)

    def accept(self, event_id: int, new: Anchors | None = None, *, undo: bool = False,
               redo: bool = False) -> None:
        if undo:
            self.redo.append(self.states.pop())
        elif redo:
            self.states.append(self.redo.pop())
        else:
            assert new is not None
            self.states.append(new)
            self.redo.clear()
        self.after.append((event_id, dict(self.now)))


@contextlib.contextmanager
def two_servers(backend: str) -> Iterator[tuple[Project, Project]]:
    with tempfile.TemporaryDirectory() as tmp, backend_env(backend) as url:
        a = make_project(Path(tmp) / "site", n=N_POINTS)
        b = Project(a.root, db=url or "sqlite")
        try:
            yield a, b
        finally:
            a.close()
            b.close()


def _run(ops: list[Op], backend: str) -> None:
    model = Model()
    with two_servers(backend) as servers:
        for n, (kind, c, lag, point, frac) in enumerate(ops):
            project = servers[c % 2]
            base = max(0, model.version - lag)
            to = (float(n), float(c))  # a position no earlier move had
            target = round(frac * model.version)
            if kind in ("move", "reset"):
                ok = base <= model.version and not model.changed_since(point, base)
                valid = kind == "move" or point in model.now
            else:
                ok = base == model.version
                valid = {"undo": len(model.states) > 1, "redo": bool(model.redo)}.get(kind, True)
            try:
                ev = corrections.append(
                    project, kind, user=f"c{c}", base_version=base,
                    point=point if kind in ("move", "reset") else None,
                    to=to if kind == "move" else None,
                    target=target if kind == "restore" else None,
                    heading_deg=None if n % 3 == 0 or kind != "move" else float(n % 360))
            except ConflictError as exc:
                assert not ok, f"{kind} {point}: refused, its location unchanged since {base}"
                assert exc.current_version == model.version
                continue
            except InputError:
                assert ok and not valid, f"{kind} {point}: InputError for a valid edit"
                continue
            assert ok and valid, f"{kind} {point} accepted on stale base {base}"
            if kind == "move":
                model.accept(ev.id, {**model.now, point: to})
            elif kind == "reset":
                model.accept(ev.id, {k: v for k, v in model.now.items() if k != point})
            elif kind == "restore":
                model.accept(ev.id, dict(model.at(target)))
            else:
                model.accept(ev.id, undo=kind == "undo", redo=kind == "redo")
        for p in servers:
            assert corrections.state(p).anchors == model.now
            assert corrections.replay(corrections.events(p)).anchors == model.now
            assert corrections.state(p).version == model.version
            # each anchor names the move it comes from, with that move's heading (every move
            # has its own position, so the model's anchor identifies the event)
            log = {e.id: e for e in corrections.events(p)}
            moves = corrections.effective_moves(p)
            assert set(moves) == set(model.now)
            for point, (eid, heading) in moves.items():
                assert log[eid].kind == "move" and log[eid].to_xy == model.now[point]
                assert heading == log[eid].heading_deg


@pytest.mark.parametrize("backend", BACKENDS)
def test_any_interleaving_of_clients_is_per_location_linearizable(backend: str) -> None:
    examples = 100 if backend == "sqlite" else 20

    @settings(max_examples=examples, deadline=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(st.lists(_op, max_size=30))
    def check(ops: list[Op]) -> None:
        _run(ops, backend)

    check()
