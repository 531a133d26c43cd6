"""The corrections log: an append-only list of events, and the state it implies.

Every localization correction is one row of the ``events`` table (who, when, which location,
from where to where).  Nothing is ever updated or deleted: the current set of anchors, and so the
corrected path (:func:`rovermap.fabric.stretch`, paper section III.B), is a pure function of the
event list, :func:`replay`.

Event kinds
-----------
``move``     anchor location ``point`` at ``to`` (its previous position is kept in ``from``),
             optionally with the rover's heading there (``heading_deg``); ``auto`` marks a move
             the localizer made rather than a person.
``reset``    remove the correction of ``point`` (it follows the fabric stretch again).
``restore``  make the anchors equal to their state right after event ``target``.
``undo``     revert the most recent edit (move, reset or restore) not yet undone.
``redo``     re-apply the most recently undone edit, if no new edit came since.

Staleness
---------
Every edit carries the version it was based on (what its author was looking at), and nobody's
change is ever silently overwritten:

- a ``move`` or ``reset`` of location P based on version V is refused (:class:`ConflictError`,
  naming the version that changed P) only when an event after V changed P's anchor: a move or
  reset of P, or an undo, redo or restore whose change touches P.  Edits of other locations
  since V do not make it stale, so many people can correct different locations at once;
- ``undo``, ``redo`` and ``restore`` are site-wide and linear, as in an editor: they are
  refused unless based on the current version, so a user always undoes what they are looking
  at.

The *version* of a site is the id of its last event (0 for none).

Each :class:`~rovermap.project.Project` keeps the replayed state in memory, keyed by the id
(and stamp) of the last event it has seen; every read or write first checks that event is still
in the database and reads only the newer ones (other processes' commits), inside the caller's
transaction, so the database stays the truth with any number of servers sharing it.  A write
therefore costs a few indexed reads, not a replay of the whole log.

A committed event is durable: the database runs in WAL mode with ``synchronous=FULL``, and
:func:`append` returns only after ``COMMIT``.
"""

from __future__ import annotations

import math
import threading
import unicodedata
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import ConflictError, InputError, NotFoundError
from .models import Correction
from .project import Project

Anchors = dict[int, tuple[float, float]]
Diff = dict[int, tuple[tuple[float, float] | None, tuple[float, float] | None]]


@dataclass
class State:
    """The anchors after a prefix of the log, with the undo and redo stacks."""

    anchors: Anchors = field(default_factory=dict)
    undo: list[tuple[int, Diff]] = field(default_factory=list)
    redo: list[tuple[int, Diff]] = field(default_factory=list)
    snapshots: dict[int, Anchors] = field(default_factory=dict)  # at restore targets only
    version: int = 0
    changed: dict[int, int] = field(default_factory=dict)
    """Per location, the id of the last event that changed its anchor (move, reset, or an
    undo, redo or restore touching it): what a move or reset based on an older version
    conflicts with."""

    def copy(self) -> State:
        """A copy that shares nothing mutable with this state (diffs are never mutated)."""
        return State(dict(self.anchors), list(self.undo), list(self.redo),
                     dict(self.snapshots), self.version, dict(self.changed))


def _apply(anchors: Anchors, diff: Diff, *, reverse: bool = False) -> None:
    for p, (old, new) in diff.items():
        value = old if reverse else new
        if value is None:
            anchors.pop(p, None)
        else:
            anchors[p] = value


def _step(st: State, ev: Correction) -> None:
    """Apply one event to ``st`` in place (a restore's target must be in ``st.snapshots``,
    else it restores nothing: see :func:`replay`)."""
    diff: Diff | None = None
    touched: Diff | None = None
    if ev.kind == "move":
        assert ev.point is not None and ev.to_xy is not None
        diff = {ev.point: (st.anchors.get(ev.point), ev.to_xy)}
    elif ev.kind == "reset":
        assert ev.point is not None
        diff = {ev.point: (st.anchors.get(ev.point), None)}
    elif ev.kind == "restore":
        target = st.snapshots.get(ev.target or 0, {}) if ev.target else {}
        keys = set(target) | set(st.anchors)
        diff = {p: (st.anchors.get(p), target.get(p)) for p in keys
                if st.anchors.get(p) != target.get(p)}
    elif ev.kind == "undo" and st.undo:
        eid, touched = st.undo.pop()
        _apply(st.anchors, touched, reverse=True)
        st.redo.append((eid, touched))
    elif ev.kind == "redo" and st.redo:
        eid, touched = st.redo.pop()
        _apply(st.anchors, touched)
        st.undo.append((eid, touched))
    if diff is not None:
        _apply(st.anchors, diff)
        st.undo.append((ev.id, diff))
        st.redo.clear()
        touched = diff
    for p in touched or ():
        st.changed[p] = ev.id
    st.version = ev.id


def replay(events: list[Correction]) -> State:
    """The state implied by ``events`` (in id order).

    A restore to version T brings back the anchors right after the last event with an id of
    at most T (ids may have gaps).

    Examples
    --------
    >>> ev = [Correction(1, "", "a", "move", 5, None, (1.0, 2.0), None),
    ...       Correction(2, "", "a", "move", 9, None, (3.0, 4.0), None),
    ...       Correction(3, "", "a", "undo", None, None, None, None)]
    >>> replay(ev).anchors
    {5: (1.0, 2.0)}
    >>> replay(ev + [Correction(4, "", "a", "redo", None, None, None, None)]).anchors
    {5: (1.0, 2.0), 9: (3.0, 4.0)}
    >>> replay(ev).changed  # location 9 was last changed by the undo
    {5: 1, 9: 3}
    """
    st = State()
    # Snapshots are kept only where a restore will need them (restore targets).
    wanted = sorted({ev.target for ev in events if ev.kind == "restore" and ev.target})
    k = 0
    for i, ev in enumerate(events):
        _step(st, ev)
        upto = events[i + 1].id if i + 1 < len(events) else None
        while k < len(wanted) and wanted[k] < ev.id:
            k += 1  # a target before the first event: nothing to bring back
        while k < len(wanted) and (upto is None or wanted[k] < upto):
            st.snapshots[wanted[k]] = dict(st.anchors)
            k += 1
    return st


class _Cache:
    """One project's replayed state, keyed by the last event it includes (see the module
    docstring): ``stamp`` is that event's ``(id, ts, user, kind, point)``, checked against
    the database before the state is used."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.state = State()
        self.tagged = State()
        """The same log replayed with each move's ``to`` replaced by ``(event id, heading)``
        (:func:`_tag`): its anchors name the event each location's anchor comes from."""
        self.stamp: tuple[Any, ...] = (0,)


_CACHES: weakref.WeakKeyDictionary[Project, _Cache] = weakref.WeakKeyDictionary()
_CACHES_LOCK = threading.Lock()


def _cache(project: Project) -> _Cache:
    with _CACHES_LOCK:
        c = _CACHES.get(project)
        if c is None:
            c = _CACHES[project] = _Cache()
        return c


def _stamp(ev: Correction) -> tuple[Any, ...]:
    return (ev.id, ev.ts, ev.user, ev.kind, ev.point)


NO_HEADING = math.inf
"""The heading slot of a tagged move that carries none (:func:`_tag`)."""


def _tag(ev: Correction) -> Correction:
    """``ev`` with a move's ``to`` replaced by ``(id, heading_deg or NO_HEADING)``: replaying
    tagged events gives, per anchored location, the move its anchor comes from."""
    if ev.kind != "move":
        return ev
    h = NO_HEADING if ev.heading_deg is None else float(ev.heading_deg)
    return Correction(ev.id, ev.ts, ev.user, ev.kind, ev.point, ev.from_xy, (float(ev.id), h),
                      ev.target)


def _advance(db: Any, cache: _Cache) -> State:
    """``cache.state`` brought up to what ``db`` sees (call with ``cache.lock`` held).

    The cached state is used only if the last event it includes is still in the database,
    unchanged; then only newer events are read.  A new restore, or a database that is not the
    one cached, replays the whole log.
    """
    st, tagged = cache.state, cache.tagged
    # one read: the cached state's last event (to check it) and every newer one
    new = [_row(r) for r in db.execute("SELECT * FROM events WHERE id >= ? ORDER BY id",
                                       (st.version,))]
    if st.version:
        if not new or _stamp(new[0]) != cache.stamp:
            st, tagged = State(), State()
            new = [_row(r) for r in db.execute("SELECT * FROM events ORDER BY id")]
        else:
            new = new[1:]
    if any(ev.kind == "restore" for ev in new):
        old = [_row(r) for r in db.execute("SELECT * FROM events WHERE id <= ? ORDER BY id",
                                           (st.version,))] if st.version else []
        st = replay(old + new)
        tagged = replay([_tag(ev) for ev in old + new])
    else:
        for ev in new:
            _step(st, ev)
            _step(tagged, _tag(ev))
    if new:
        cache.stamp = _stamp(new[-1])
    elif not st.version:
        cache.stamp = (0,)
    cache.state, cache.tagged = st, tagged
    return st


def events(project: Project, *, after: int = 0) -> list[Correction]:
    """The log, oldest first (only the events with an id above ``after``)."""
    rows = project.db.execute("SELECT * FROM events WHERE id > ? ORDER BY id",
                              (int(after),)).fetchall()
    return [_row(r) for r in rows]


def _row(r: Any) -> Correction:
    fx = None if r["from_x"] is None else (r["from_x"], r["from_y"])
    tx = None if r["to_x"] is None else (r["to_x"], r["to_y"])
    return Correction(r["id"], r["ts"], r["user"], r["kind"], r["point"], fx, tx, r["target"],
                      r["heading_deg"], bool(r["auto"]))


def version(project: Project) -> int:
    """The site's correction version: the id of its last event (0 when there is none)."""
    return int(project.db.execute("SELECT COALESCE(MAX(id), 0) FROM events").fetchone()[0])


def state(project: Project) -> State:
    """The current state (anchors, undo/redo stacks) of ``project``: a copy, free to change.

    The same as ``replay(events(project))``, from the cached state and the newer events.
    """
    c = _cache(project)
    with c.lock:
        return _advance(project.db, c).copy()


def effective_moves(project: Project) -> dict[int, tuple[int, float | None]]:
    """Per anchored location, the move its anchor comes from: ``(event id, heading_deg)``
    (``None`` when that move set no heading), after undo, redo and restore; from the cached
    state, like :func:`state`."""
    c = _cache(project)
    with c.lock:
        _advance(project.db, c)
        return {p: (int(eid), None if h == NO_HEADING else h)
                for p, (eid, h) in c.tagged.anchors.items()}


def _check_xy(x: Any, y: Any) -> tuple[float, float]:
    try:
        fx, fy = float(x), float(y)
    except (TypeError, ValueError) as exc:
        raise InputError(f"position must be two numbers, got {x!r}, {y!r}") from exc
    if not (math.isfinite(fx) and math.isfinite(fy)):
        raise InputError(f"position must be finite, got {fx!r}, {fy!r}")
    if abs(fx) > 1e8 or abs(fy) > 1e8:
        raise InputError(f"position {fx}, {fy} is implausibly far from the site (> 100,000 km)")
    return fx, fy


def check_user(user: str) -> str:
    """``user`` as stored: stripped, 1-64 characters, no control characters.

    Examples
    --------
    >>> check_user("  ann ")
    'ann'
    >>> check_user("ann\\nbob")
    Traceback (most recent call last):
    ...
    rovermap.errors.InputError: user name 'ann\\nbob' contains a control character
    """
    name = (user or "").strip()
    if not name:
        return "anonymous"
    if any(unicodedata.category(c).startswith("C") for c in name):
        raise InputError(f"user name {name!r} contains a control character")
    if len(name) > 64:
        raise InputError(f"user name {name[:20]!r}... is longer than 64 characters")
    return name


def _check_heading(h: Any) -> float | None:
    if h is None:
        return None
    if isinstance(h, bool) or not isinstance(h, int | float) or not math.isfinite(h):
        raise InputError(f"heading must be a finite number of degrees, got {h!r}")
    return float(h) % 360.0


def append(
    project: Project,
    kind: str,
    *,
    user: str,
    base_version: int | None,
    point: int | None = None,
    to: tuple[Any, Any] | None = None,
    target: int | None = None,
    heading_deg: float | None = None,
    auto: bool = False,
    also: Callable[[Any], None] | None = None,
    keep_heading: bool = False,
) -> Correction:
    """Validate and append one event; return it once it is committed (durable).

    ``base_version`` is the version the client saw.  A ``move`` or ``reset`` of a location is
    refused with :class:`ConflictError` (nothing changes) when an event after it changed that
    location's anchor; an ``undo``, ``redo`` or ``restore`` when it is not the current version
    (the module docstring).  ``None`` skips the check (the CLI acting on the newest state).
    ``heading_deg`` (degrees, stored modulo 360) is only for a move.  ``also(db)`` runs in
    the same transaction, after the checks and before the event is written: a change that must
    commit with the event or not at all (accepting a proposal); an error it raises rolls both
    back.  ``keep_heading``: a move without ``heading_deg`` takes the heading of the move the
    location's anchor comes from, if it set one (:func:`effective_moves`), and stores it: a
    drag of a location an accepted proposal turned moves its mosaic without turning it back.
    """
    if kind not in ("move", "reset", "undo", "redo", "restore"):
        raise InputError(f"unknown correction kind {kind!r}")
    user = check_user(user)
    to_xy = _check_xy(*to) if to is not None else None
    heading = _check_heading(heading_deg)
    if heading is not None and kind != "move":
        raise InputError(f"only a move sets a heading, not a {kind}")
    if kind == "move" and to_xy is None:
        raise InputError("a move needs a position")
    cache = _cache(project)
    with project.transaction() as db:
        with cache.lock:  # the cache is read here and only advanced from committed events
            st = _advance(db, cache)
            point, target, from_xy = _check_edit(db, st, kind, base_version, point, target)
            if keep_heading and kind == "move" and heading is None and point is not None:
                kept = cache.tagged.anchors.get(point)
                if kept is not None and kept[1] != NO_HEADING:
                    heading = kept[1]
        if also is not None:
            also(db)
        row = db.execute(
            'INSERT INTO events ("user", kind, point, from_x, from_y, to_x, to_y, target, '
            "heading_deg, auto) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING *",
            (user, kind, point, *(from_xy or (None, None)), *(to_xy or (None, None)), target,
             heading, int(bool(auto))),
        ).fetchone()
    return _row(row)


def _check_edit(db: Any, st: State, kind: str, base_version: int | None, point: int | None,
                target: int | None
                ) -> tuple[int | None, int | None, tuple[float, float] | None]:
    """Refuse an edit that is stale or invalid on ``st`` (the state the database holds now);
    return its ``point``, ``target`` and the ``from`` position of a move or reset."""
    current = st.version
    if base_version is not None and int(base_version) > current:
        raise ConflictError(
            f"your version {base_version} is newer than the site's ({current}): the site "
            "was replaced; refresh and try again", current_version=current)
    if kind not in ("move", "reset"):
        if base_version is not None and int(base_version) != current:
            raise ConflictError(
                f"the traverse changed since you loaded it (your version {base_version}, "
                f"current {current}): someone else corrected it; refresh and try again",
                current_version=current)
        if kind == "undo" and not st.undo:
            raise InputError("nothing to undo")
        if kind == "redo" and not st.redo:
            raise InputError("nothing to redo")
        if kind == "restore" and (target is None or not (0 <= int(target) <= current)):
            raise NotFoundError(f"no version {target!r} to restore (current is {current})")
        return None, None if target is None else int(target), None
    if point is None or not (0 <= int(point) < 2**62) or db.execute(
            "SELECT 1 FROM traverse_points WHERE idx = ?", (int(point),)).fetchone() is None:
        n = int(db.execute("SELECT COUNT(*) FROM traverse_points").fetchone()[0])
        raise NotFoundError(f"no traverse location {point!r} (the traverse has {n})")
    point = int(point)
    changed = st.changed.get(point, 0)
    if base_version is not None and changed > int(base_version):
        raise ConflictError(
            f"location {point} changed since you loaded it (your version {base_version}; "
            f"someone else changed it at version {changed}, current {current}): refresh "
            "and try again", current_version=current)
    if kind == "reset" and point not in st.anchors:
        raise InputError(f"location {point} has no correction to reset")
    from_xy = st.anchors.get(point)
    if from_xy is None:
        from_xy = _current_position(db, st.anchors, point)
    return point, None, from_xy


def move(
    project: Project,
    point: int,
    to: tuple[float, float],
    *,
    user: str,
    base_version: int | None,
    heading_deg: float | None = None,
    auto: bool = False,
    also: Callable[[Any], None] | None = None,
    keep_heading: bool = False,
) -> Correction:
    """Anchor location ``point`` at ``to`` (:func:`append` of a ``move``)."""
    return append(project, "move", user=user, base_version=base_version, point=point, to=to,
                  heading_deg=heading_deg, auto=auto, also=also, keep_heading=keep_heading)


def _current_position(db: Any, anchors: Anchors, point: int) -> tuple[float, float]:
    """Where ``point`` is drawn now (reported position stretched by the current anchors).

    Only the segment between the anchors around ``point`` is read and stretched: the fabric
    stretch of a segment depends on nothing else (paper section III.B).
    """
    before = [a for a in anchors if a <= point]
    after = [a for a in anchors if a > point]
    lo = max(before) if before else 0
    hi = min(after) if after else point
    rows = db.execute("SELECT x, y FROM traverse_points WHERE idx BETWEEN ? AND ? ORDER BY idx",
                      (lo, hi)).fetchall()
    seg = np.array([tuple(r) for r in rows], dtype=np.float64).reshape(-1, 2)
    sub = {i - lo: anchors[i] for i in (lo, hi) if i in anchors}
    pos = corrected_positions(seg, sub)
    return float(pos[point - lo, 0]), float(pos[point - lo, 1])


def _reported(db: Any) -> np.ndarray:
    rows = db.execute("SELECT x, y FROM traverse_points ORDER BY idx").fetchall()
    return np.array([tuple(r) for r in rows], dtype=np.float64).reshape(-1, 2)


def corrected_positions(reported: np.ndarray, anchors: Anchors) -> np.ndarray:
    """The corrected path: the fabric stretch of ``reported`` through ``anchors``."""
    if reported.shape[0] == 0:
        return reported.copy()
    if not anchors:
        return reported.copy()
    from .fabric import stretch

    return np.asarray(stretch(reported, anchors), dtype=np.float64)


def current_positions(project: Project) -> tuple[np.ndarray, Anchors]:
    """``(positions (n, 2), anchors)``: the corrected path of ``project`` and its anchors."""
    anchors = state(project).anchors
    xy = _reported(project.db)
    return corrected_positions(xy, anchors), anchors


def history(project: Project, point: int | None = None) -> list[dict[str, Any]]:
    """The log as JSON-ready dicts (optionally only the events naming ``point``)."""
    out = []
    for e in events(project):
        if point is not None and e.point != point:
            continue
        out.append({"id": e.id, "ts": e.ts, "user": e.user, "kind": e.kind, "point": e.point,
                    "from": list(e.from_xy) if e.from_xy else None,
                    "to": list(e.to_xy) if e.to_xy else None, "target": e.target,
                    "heading_deg": e.heading_deg, "auto": e.auto})
    return out
