"""The project folder: one site, its SQLite database, its tile pyramids, its imported files.

Layout of a project folder ``DATA`` (``./rovermap-data`` by default, ``--data`` or
``ROVERMAP_DATA``)::

    DATA/rovermap.sqlite        the site database (WAL): frame, layers, traverse, corrections
    DATA/rovermap.sqlite-lock   where this host's writers queue (Project.transaction; empty)
    DATA/tiles/<layer>/         one tile pyramid per layer: pyramid.json + {z}/{x}/{y}.<ext>
    DATA/imports/               copies of imported source files (DEMs kept for the query tool)
    DATA/navcam/<location>/     per-location Navcam products (DEM GeoTIFF, overhead image)

A pyramid folder is complete exactly when its ``pyramid.json`` exists: builders write into a
temporary sibling and rename it into place as the last step.

The database is opened with ``journal_mode=WAL`` and ``synchronous=FULL`` so that a committed
transaction (an acknowledged correction) survives ``kill -9`` and power loss.

The schema has a version (``PRAGMA user_version``, :data:`SCHEMA_VERSION`); opening an older
database upgrades it in place, in one transaction (:data:`MIGRATIONS`).  Foreign keys are real
(a mosaic row goes with its layer).  Every change counter (``traverse_version``,
``mosaics_version``, ``layers_version``) is bumped in the same transaction as its change.

A team deployment keeps the repository in PostgreSQL instead (``DATA/database-url``,
``$ROVERMAP_DB`` or ``Project(..., db=URL)``; see :mod:`rovermap.db.postgres`); the tiles
stay in the folder.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
import threading
import time
import weakref
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .body import SiteFrame
from .errors import InputError, NotFoundError
from .models import Place, Traverse

try:
    import fcntl
except ImportError:  # pragma: no cover - not on Windows: writers wait in SQLite's busy handler
    fcntl = None  # type: ignore[assignment]

DEFAULT_DATA = Path("rovermap-data")
DB_NAME = "rovermap.sqlite"

SCHEMA = """
-- version 1: the schema of sessions 1-3 (databases without a user_version are at 1)
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS layers (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('image', 'dem', 'mosaic')),
    position INTEGER NOT NULL,
    visible INTEGER NOT NULL DEFAULT 1,
    opacity REAL NOT NULL DEFAULT 1.0,
    source TEXT,
    info TEXT NOT NULL DEFAULT '{}'
);
CREATE TABLE IF NOT EXISTS traverse_points (
    idx INTEGER PRIMARY KEY,
    sol INTEGER NOT NULL, site INTEGER NOT NULL, drive INTEGER NOT NULL,
    x REAL NOT NULL, y REAL NOT NULL, z REAL,
    heading REAL, pairs INTEGER NOT NULL DEFAULT 0,
    cx REAL, cy REAL,
    props TEXT
);
CREATE INDEX IF NOT EXISTS traverse_site_drive ON traverse_points (site, drive);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    ts TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    user TEXT NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('move', 'reset', 'undo', 'redo', 'restore')),
    point INTEGER,
    from_x REAL, from_y REAL, to_x REAL, to_y REAL,
    target INTEGER
);
CREATE TABLE IF NOT EXISTS places (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL, kind TEXT NOT NULL DEFAULT 'feature',
    x REAL NOT NULL, y REAL NOT NULL, props TEXT NOT NULL DEFAULT '{}'
);
CREATE TABLE IF NOT EXISTS location_meta (
    id INTEGER PRIMARY KEY,
    site INTEGER NOT NULL, drive INTEGER NOT NULL,
    kind TEXT NOT NULL, data TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS location_meta_sd ON location_meta (site, drive);
CREATE TABLE IF NOT EXISTS mosaics (
    point INTEGER PRIMARY KEY,
    layer_id TEXT NOT NULL,
    dem_path TEXT NOT NULL,
    info TEXT NOT NULL DEFAULT '{}',
    draw_order INTEGER NOT NULL DEFAULT 0
);
"""

SCHEMA_VERSION = 3
"""The schema this code writes (``PRAGMA user_version``; on PostgreSQL ``meta.schema_version``);
older databases are upgraded in place."""

MIGRATIONS: dict[int, str] = {
    # 1 -> 2: events name their heading and whether a localizer made them; localization
    # proposals; accounts; mosaics are layers (a layers row of kind 'mosaic') and go with them.
    2: """
ALTER TABLE events ADD COLUMN heading_deg REAL;
ALTER TABLE events ADD COLUMN auto INTEGER NOT NULL DEFAULT 0;
CREATE TABLE proposals (
    point INTEGER PRIMARY KEY,
    x REAL, y REAL, heading_deg REAL, confidence REAL, confident INTEGER,
    status TEXT CHECK (status IN ('open', 'accepted', 'rejected')),
    created TEXT
);
CREATE TABLE users (
    name TEXT PRIMARY KEY,
    role TEXT NOT NULL CHECK (role IN ('viewer', 'editor', 'admin')),
    password_hash TEXT NOT NULL,
    created TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
CREATE TABLE credentials (
    hash TEXT PRIMARY KEY,
    user TEXT NOT NULL REFERENCES users (name) ON DELETE CASCADE,
    kind TEXT NOT NULL CHECK (kind IN ('session', 'token')),
    created TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    expires REAL
);
CREATE INDEX credentials_user ON credentials (user);
INSERT INTO layers (id, name, kind, position, visible, opacity, source, info)
    SELECT m.layer_id, 'Navcam ' || m.point, 'mosaic',
           (SELECT COALESCE(MAX(position), -1) + 1 FROM layers) + m.draw_order, 1, 1.0, NULL,
           m.info
    FROM mosaics m WHERE m.layer_id NOT IN (SELECT id FROM layers);
CREATE TABLE mosaics_v2 (
    point INTEGER PRIMARY KEY,
    layer_id TEXT NOT NULL REFERENCES layers (id) ON DELETE CASCADE,
    dem_path TEXT NOT NULL,
    info TEXT NOT NULL DEFAULT '{}',
    draw_order INTEGER NOT NULL DEFAULT 0
);
INSERT INTO mosaics_v2 SELECT point, layer_id, dem_path, info, draw_order FROM mosaics;
DROP TABLE mosaics;
ALTER TABLE mosaics_v2 RENAME TO mosaics;
CREATE INDEX mosaics_layer ON mosaics (layer_id);
""",
    # 2 -> 3: failed logins, shared by every server of the project (the rate limit of
    # rovermap.db.accounts holds across processes and hosts)
    3: """
CREATE TABLE login_failures (key TEXT NOT NULL, at REAL NOT NULL);
CREATE INDEX login_failures_key ON login_failures (key, at);
""",
}


DB_URL_FILE = "database-url"
"""``DATA/database-url``: where the repository lives when it is not ``rovermap.sqlite`` (a
PostgreSQL URL, written by ``rovermap db copy --to``)."""


def database_url(root: Path, explicit: str | None = None) -> str | None:
    """The PostgreSQL URL of the project in ``root``: ``explicit``, else ``$ROVERMAP_DB``,
    else ``root/database-url``; None for the project's own SQLite file."""
    url = explicit or os.environ.get("ROVERMAP_DB")
    if not url and (root / DB_URL_FILE).is_file():
        url = (root / DB_URL_FILE).read_text().strip()
    if not url or url == "sqlite":
        return None
    if not url.startswith(("postgresql://", "postgres://")):
        raise InputError(f"database {url[:60]!r}: give a postgresql:// URL (or 'sqlite')")
    return url


def data_dir(explicit: str | os.PathLike[str] | None = None) -> Path:
    """The project folder: ``explicit``, else ``$ROVERMAP_DATA``, else ``./rovermap-data``."""
    if explicit:
        return Path(explicit)
    env = os.environ.get("ROVERMAP_DATA")
    return Path(env) if env else DEFAULT_DATA


class Project:
    """A project folder and a repository over its database.

    One connection per thread (sqlite3 connections are not shared across threads).
    """

    def __init__(self, root: str | os.PathLike[str], *, create: bool = True,
                 recover: bool = True, db: str | None = None) -> None:
        self.root = Path(root)
        self.db_url = database_url(self.root, db)
        """The PostgreSQL URL the repository lives in, or None: ``DATA/rovermap.sqlite``."""
        if not create and self.db_url is None and not (self.root / DB_NAME).exists():
            raise NotFoundError(
                f"{self.root}: no rovermap project here (run `rovermap demo` or "
                "`rovermap basemap add` first, or pass --data)"
            )
        for sub in ("tiles", "imports", "navcam"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)
        self._local = threading.local()
        self._pool: Any = None  # rovermap.db.postgres.Pool, made on first use
        self._queue_lock = threading.RLock()
        self._queue_depth = 0
        self._queue_fd: tuple[int, int] | None = None  # (pid that opened it, fd)
        self._queue_close: Callable[[], Any] = lambda: None
        self._migrate()
        if recover:  # finish or undo what killed builds left (rovermap.build.recover)
            from .build import recover as _recover

            _recover(self)

    # -- paths -------------------------------------------------------------------------------
    @property
    def db_path(self) -> Path:
        return self.root / DB_NAME

    @property
    def tiles_dir(self) -> Path:
        return self.root / "tiles"

    @property
    def imports_dir(self) -> Path:
        return self.root / "imports"

    @property
    def navcam_dir(self) -> Path:
        return self.root / "navcam"

    # -- connection --------------------------------------------------------------------------
    @property
    def backend(self) -> str:
        """``"sqlite"`` or ``"postgresql"``."""
        return "sqlite" if self.db_url is None else "postgresql"

    @property
    def db(self) -> sqlite3.Connection:
        """This thread's connection (a :class:`rovermap.db.postgres.Connection`, which speaks
        the same calls, when the project lives in PostgreSQL)."""
        conn = getattr(self._local, "conn", None)
        if conn is None and self.db_url is not None:
            lease = self.pg_pool().lease()  # back to the pool when this thread ends
            self._local.lease = lease
            conn = self._local.conn = lease.conn
        if conn is None:
            conn = sqlite3.connect(self.db_path, timeout=30.0, isolation_level=None)
            conn.row_factory = sqlite3.Row
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=FULL")
            conn.execute("PRAGMA foreign_keys=ON")
            self._local.conn = conn
        return conn

    def pg_pool(self) -> Any:
        """This project's :class:`rovermap.db.postgres.Pool` (PostgreSQL only)."""
        assert self.db_url is not None
        with self._queue_lock:
            if self._pool is None:
                from .db.postgres import Pool

                self._pool = Pool(self.db_url)
            return self._pool

    def warm(self, n: int) -> None:
        """Have ``n`` database connections open and idle (PostgreSQL; a no-op on SQLite,
        whose connections are cheap): a server calls it at start."""
        if self.db_url is not None:
            self.pg_pool().warm(n)

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """``BEGIN IMMEDIATE`` ... ``COMMIT`` (or ``ROLLBACK`` on error).

        On SQLite, writers of this project (threads and processes on this host) first queue on
        a blocking lock (:meth:`_write_queue`), so a waiting writer wakes as soon as the last
        one commits instead of sleeping in SQLite's busy handler (1, 2, 5, ... 100 ms steps);
        SQLite's own lock stays what guarantees one writer at a time.

        On PostgreSQL the same: one write transaction at a time (an advisory lock), and the
        commit notifies every server (``NOTIFY rovermap``).
        """
        db = self.db
        pg = self.db_url is not None
        with contextlib.ExitStack() as stack:
            if pg:
                db.begin_write()  # type: ignore[attr-defined]
            else:
                stack.enter_context(self._write_queue())
                db.execute("BEGIN IMMEDIATE")
            try:
                yield db
            except BaseException:
                if pg:
                    db.rollback()
                else:
                    db.execute("ROLLBACK")
                raise
            if pg:
                db.commit_write()  # type: ignore[attr-defined]
            else:
                db.execute("COMMIT")

    @contextmanager
    def _write_queue(self) -> Iterator[None]:
        """Hold this project's write queue: a lock for the threads of this process, then an
        exclusive ``flock`` on ``rovermap.sqlite-lock`` for the processes of this host (the
        kernel drops it when a process dies).

        Only a speed-up: a writer that does not queue (another program) is still kept out by
        SQLite's lock, and waits in its busy handler; a writer that could not queue within
        :data:`QUEUE_SECONDS` goes on to that busy handler too, rather than waiting forever.
        """
        if fcntl is None or not self._queue_lock.acquire(timeout=QUEUE_SECONDS):
            yield
            return
        try:
            if self._queue_depth:  # nested: BEGIN itself will refuse it
                self._queue_depth += 1
                try:
                    yield
                finally:
                    self._queue_depth -= 1
                return
            if self._queue_fd is None or self._queue_fd[0] != os.getpid():
                fd = os.open(self.root / (DB_NAME + "-lock"), os.O_RDWR | os.O_CREAT, 0o600)
                self._queue_fd = (os.getpid(), fd)
                self._queue_close = weakref.finalize(self, os.close, fd)
            fd = self._queue_fd[1]
            locked = _flock(fd, QUEUE_SECONDS)
            self._queue_depth += 1
            try:
                yield
            finally:
                self._queue_depth -= 1
                if locked:
                    fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            self._queue_lock.release()

    def _migrate(self) -> None:
        """Create or upgrade the schema to :data:`SCHEMA_VERSION`, in one transaction.

        Several processes may open a project at once: the version is re-read under the write
        lock, so exactly one of them upgrades and the others see the result.
        """
        if self.db_url is not None:
            self._migrate_pg()
            return
        if int(self.db.execute("PRAGMA user_version").fetchone()[0]) == SCHEMA_VERSION:
            return
        with self.transaction() as db:
            v = int(db.execute("PRAGMA user_version").fetchone()[0])
            if v > SCHEMA_VERSION:
                raise InputError(
                    f"{self.db_path}: the database has schema version {v}, newer than this "
                    f"rovermap understands ({SCHEMA_VERSION}); upgrade rovermap")
            if v == 0:
                for stmt in _statements(SCHEMA):
                    db.execute(stmt)
                v = 1
            for to in range(v + 1, SCHEMA_VERSION + 1):
                for stmt in _statements(MIGRATIONS[to]):
                    db.execute(stmt)
            bad = db.execute("PRAGMA foreign_key_check").fetchall()
            if bad:
                raise InputError(f"{self.db_path}: {len(bad)} rows break a foreign key after "
                                 f"the upgrade to schema version {SCHEMA_VERSION}: "
                                 f"{[tuple(r) for r in bad[:5]]}")
            db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    def _migrate_pg(self) -> None:
        from .db import postgres

        db: Any = self.db
        if postgres.has_schema(db) and self.schema_version == SCHEMA_VERSION:
            return
        with self.transaction():
            if not postgres.has_schema(db):
                postgres.create_schema(db)
                db.execute("INSERT INTO meta (key, value) VALUES ('schema_version', ?)",
                           (str(postgres.VERSION),))
            v = self.schema_version
            if v > SCHEMA_VERSION:
                raise InputError(
                    f"{self.db_url}: the database has schema version {v}, newer than this "
                    f"rovermap understands ({SCHEMA_VERSION}); upgrade rovermap")
            for to in range(v + 1, SCHEMA_VERSION + 1):
                for stmt in _statements(postgres.MIGRATIONS[to]):
                    db.execute(stmt)
            if v != SCHEMA_VERSION:
                db.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'",
                           (str(SCHEMA_VERSION),))

    @property
    def schema_version(self) -> int:
        if self.db_url is not None:
            row = self.db.execute("SELECT value FROM meta WHERE key = 'schema_version'"
                                  ).fetchone()
            return 0 if row is None else int(row[0])
        return int(self.db.execute("PRAGMA user_version").fetchone()[0])

    def close(self) -> None:
        """Close this thread's connection (and, on PostgreSQL, the idle ones of the pool)."""
        conn = getattr(self._local, "conn", None)
        lease = getattr(self._local, "lease", None)
        if lease is not None:
            lease.close()
            self._local.lease = None
        elif conn is not None:
            conn.close()
        self._local.conn = None
        if self._pool is not None:
            self._pool.close()
        if self._queue_lock.acquire(timeout=QUEUE_SECONDS):
            try:
                if self._queue_depth == 0 and self._queue_fd is not None:
                    self._queue_close()
                    self._queue_fd = None
            finally:
                self._queue_lock.release()

    # -- meta / site frame -------------------------------------------------------------------
    def get_meta(self, key: str, default: Any = None) -> Any:
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return default if row is None else json.loads(row[0])

    def set_meta(self, key: str, value: Any) -> None:
        with self.transaction() as db:
            db.execute(
                "INSERT INTO meta (key, value) VALUES (?, ?) "
                "ON CONFLICT (key) DO UPDATE SET value = excluded.value",
                (key, json.dumps(value)),
            )

    @property
    def site(self) -> SiteFrame | None:
        """The site frame, or None before the first basemap or demo defines it."""
        d = self.get_meta("site")
        return None if d is None else SiteFrame.from_dict(d)

    def set_site(self, site: SiteFrame, *, name: str | None = None) -> None:
        self.set_meta("site", site.to_dict())
        if name is not None:
            self.set_meta("site_name", name)

    def require_site(self) -> SiteFrame:
        s = self.site
        if s is None:
            raise NotFoundError(f"{self.root}: the site has no frame yet; add a basemap first")
        return s

    # -- layers ------------------------------------------------------------------------------
    def add_layer(
        self, layer_id: str, name: str, kind: str, info: dict[str, Any],
        *, source: str | None = None, opacity: float = 1.0, visible: bool = True,
    ) -> None:
        """Register (or replace) a layer; new layers go on top of the image/dem stack.

        Replacing keeps the row (an upsert, not a delete and insert), so what refers to the
        layer (its mosaic) stays.
        """
        with self.transaction() as db:
            _upsert_layer(db, layer_id, name, kind, info, source=source, opacity=opacity,
                          visible=visible)
            _bump(db, "layers_version")

    def layers(self, kind: str | None = None) -> list[dict[str, Any]]:
        """All layers, bottom first, each as a dict with its ``info`` decoded."""
        q = "SELECT * FROM layers" + (" WHERE kind = ?" if kind else "") + " ORDER BY position"
        rows = self.db.execute(q, (kind,) if kind else ()).fetchall()
        return [dict(r) | {"info": json.loads(r["info"]), "visible": bool(r["visible"])}
                for r in rows]

    def layer(self, layer_id: str) -> dict[str, Any]:
        for lay in self.layers():
            if lay["id"] == layer_id:
                return lay
        raise NotFoundError(f"no layer {layer_id!r}")

    def update_layer(self, layer_id: str, **fields: Any) -> dict[str, Any]:
        """Change ``visible``, ``opacity`` or ``position`` of a layer."""
        allowed = {"visible", "opacity", "position", "name"}
        bad = set(fields) - allowed
        if bad:
            raise InputError(f"cannot change layer field(s) {sorted(bad)}")
        with self.transaction() as db:
            if db.execute("SELECT 1 FROM layers WHERE id = ?", (layer_id,)).fetchone() is None:
                raise NotFoundError(f"no layer {layer_id!r}")
            for k, v in fields.items():
                db.execute(f"UPDATE layers SET {k} = ? WHERE id = ?", (v, layer_id))
            _bump(db, "layers_version")
        return self.layer(layer_id)

    def remove_layer(self, layer_id: str) -> None:
        """Unregister a layer; its mosaic row, if any, goes with it (``ON DELETE CASCADE``)."""
        with self.transaction() as db:
            had_mosaic = db.execute("SELECT 1 FROM mosaics WHERE layer_id = ?",
                                    (layer_id,)).fetchone() is not None
            db.execute("DELETE FROM layers WHERE id = ?", (layer_id,))
            _bump(db, "layers_version")
            if had_mosaic:
                _bump(db, "mosaics_version")

    # -- traverse ----------------------------------------------------------------------------
    def set_traverse(self, trav: Traverse, *, append: bool = False) -> int:
        """Store a reported traverse (replacing it, or appending rows); returns rows written."""
        rows = _traverse_rows(trav)
        with self.transaction() as db:
            start = 0
            if append:
                start = db.execute("SELECT COALESCE(MAX(idx), -1) + 1 FROM traverse_points"
                                   ).fetchone()[0]
            else:
                db.execute("DELETE FROM traverse_points")
            db.executemany(
                "INSERT INTO traverse_points (idx, sol, site, drive, x, y, z, heading, pairs, "
                "cx, cy, props) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [(start + i, *r) for i, r in enumerate(rows)],
            )
            _bump(db, "traverse_version")
        return len(rows)

    def traverse(self) -> Traverse | None:
        """The reported traverse, or None when none has been imported."""
        rows = self.db.execute(
            "SELECT sol, site, drive, x, y, z, heading, pairs, cx, cy, props "
            "FROM traverse_points ORDER BY idx").fetchall()
        if not rows:
            return None
        a = np.array([tuple(r)[:10] for r in rows], dtype=object)

        def f(j: int) -> np.ndarray:
            return np.array([np.nan if v is None else v for v in a[:, j]], dtype=float)

        cxy = np.column_stack([f(8), f(9)])
        return Traverse(
            xy=np.column_stack([f(3), f(4)]),
            sol=a[:, 0].astype(np.int64), site=a[:, 1].astype(np.int64),
            drive=a[:, 2].astype(np.int64), z=f(5), heading=f(6),
            pairs=a[:, 7].astype(np.int64),
            corrected_xy=None if np.isnan(cxy).all() else cxy,
            props=[json.loads(r["props"]) if r["props"] else {} for r in rows],
        )

    # -- places and location metadata --------------------------------------------------------
    def add_places(self, places: list[Place]) -> int:
        with self.transaction() as db:
            db.executemany(
                "INSERT INTO places (name, kind, x, y, props) VALUES (?, ?, ?, ?, ?)",
                [(p.name, p.kind, p.x, p.y, json.dumps(p.props)) for p in places],
            )
        return len(places)

    def places(self) -> list[Place]:
        rows = self.db.execute("SELECT name, kind, x, y, props FROM places ORDER BY id")
        return [Place(r["name"], r["x"], r["y"], r["kind"], json.loads(r["props"])) for r in rows]

    def add_location_meta(self, items: list[tuple[int, int, str, dict[str, Any]]]) -> int:
        """Attach ``(site, drive, kind, data)`` records (observations, activity plans)."""
        with self.transaction() as db:
            db.executemany(
                "INSERT INTO location_meta (site, drive, kind, data) VALUES (?, ?, ?, ?)",
                [(s, d, k, json.dumps(v)) for s, d, k, v in items],
            )
        return len(items)

    def location_meta(self, site: int, drive: int) -> list[dict[str, Any]]:
        rows = self.db.execute(
            "SELECT kind, data FROM location_meta WHERE site = ? AND drive = ? ORDER BY id",
            (site, drive))
        return [{"kind": r["kind"], "data": json.loads(r["data"])} for r in rows]

    # -- Navcam mosaics ----------------------------------------------------------------------
    def add_mosaic(self, point: int, layer_id: str, dem_path: str, info: dict[str, Any]) -> None:
        """Register the mosaic of location ``point`` and its layer (kind ``mosaic``)."""
        with self.transaction() as db:
            _upsert_layer(db, layer_id, f"Navcam {int(point)}", "mosaic", info)
            order = db.execute("SELECT COALESCE(MAX(draw_order), -1) + 1 FROM mosaics"
                               ).fetchone()[0]
            db.execute(
                "INSERT INTO mosaics (point, layer_id, dem_path, info, draw_order) "
                "VALUES (?, ?, ?, ?, ?) ON CONFLICT (point) DO UPDATE SET "
                "layer_id = excluded.layer_id, dem_path = excluded.dem_path, "
                "info = excluded.info",
                (point, layer_id, dem_path, json.dumps(info), order),
            )
            _bump(db, "mosaics_version")

    def mosaics(self) -> list[dict[str, Any]]:
        rows = self.db.execute("SELECT * FROM mosaics ORDER BY draw_order").fetchall()
        return [dict(r) | {"info": json.loads(r["info"])} for r in rows]

    def set_mosaic_order(self, point: int, where: str) -> None:
        """Bring a mosaic to the ``front`` (drawn last) or send it to the ``back``."""
        if where not in ("front", "back"):
            raise InputError(f"mosaic order must be 'front' or 'back', not {where!r}")
        with self.transaction() as db:
            if db.execute("SELECT 1 FROM mosaics WHERE point = ?", (point,)).fetchone() is None:
                raise NotFoundError(f"no mosaic at location {point}")
            agg = "MAX(draw_order) + 1" if where == "front" else "MIN(draw_order) - 1"
            db.execute(f"UPDATE mosaics SET draw_order = (SELECT {agg} FROM mosaics) "
                       "WHERE point = ?", (point,))
            _bump(db, "mosaics_version")

    # -- versions ------------------------------------------------------------------------------
    def versions(self) -> dict[str, int]:
        """The change counters a client watches, read in one statement (one snapshot).

        On SQLite the last answer of this thread's connection is kept with the connection's
        ``PRAGMA data_version`` (which changes whenever another connection, in this process
        or another, commits) and its ``total_changes`` (its own writes), both read *before*
        the counters: while neither has moved nothing was committed since, so the kept
        answer is still the current one.  A server asks on every overlay plan; the pragma
        costs a fifth of the read."""
        db = self.db
        stamp = None
        if self.db_url is None:
            stamp = (db.execute("PRAGMA data_version").fetchone()[0], db.total_changes)
            kept = getattr(self._local, "versions", None)
            if kept is not None and kept[0] is db and kept[1] == stamp:
                return dict(kept[2])
        rows = db.execute(
            "SELECT key, value FROM meta WHERE key IN "
            "('traverse_version', 'mosaics_version', 'layers_version', 'proposals_version') "
            "UNION ALL SELECT 'version', CAST(COALESCE(MAX(id), 0) AS TEXT) FROM events"
        ).fetchall()
        out = {"version": 0, "traverse_version": 0, "mosaics_version": 0, "layers_version": 0,
               "proposals_version": 0}
        out.update({r[0]: int(json.loads(r[1]) if isinstance(r[1], str) else r[1])
                    for r in rows})
        if stamp is not None:
            self._local.versions = (db, stamp, dict(out))
        return out


QUEUE_SECONDS = 30.0
"""How long a writer waits in the write queue (as long as SQLite's busy timeout)."""


def _flock(fd: int, timeout: float) -> bool:
    """Take an exclusive ``flock`` on ``fd`` within ``timeout`` seconds; whether it was taken.

    Polled (non-blocking tries, 0.1 to 2 ms apart) so that it can give up; only one thread
    per process polls (the others wait on the process's lock), and a release is seen within
    2 ms, where SQLite's busy handler sleeps up to 100 ms.
    """
    assert fcntl is not None
    deadline = time.monotonic() + timeout
    pause = 0.0001
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            if time.monotonic() > deadline:
                return False
            time.sleep(pause)
            pause = min(pause * 2, 0.002)


def _bump(db: sqlite3.Connection, key: str) -> None:
    """Add one to the counter ``key``, inside the caller's transaction (with its change)."""
    db.execute("INSERT INTO meta (key, value) VALUES (?, '1') ON CONFLICT (key) DO UPDATE "
               "SET value = CAST(CAST(meta.value AS INTEGER) + 1 AS TEXT)", (key,))


bump_counter = _bump
"""Public name of :func:`_bump`: call it inside ``with project.transaction() as db:``."""


def _upsert_layer(
    db: sqlite3.Connection, layer_id: str, name: str, kind: str, info: dict[str, Any],
    *, source: str | None = None, opacity: float = 1.0, visible: bool = True,
) -> None:
    row = db.execute("SELECT position FROM layers WHERE id = ?", (layer_id,)).fetchone()
    pos = (db.execute("SELECT COALESCE(MAX(position), -1) + 1 FROM layers").fetchone()[0]
           if row is None else row[0])
    db.execute(
        "INSERT INTO layers (id, name, kind, position, visible, opacity, source, info) "
        "VALUES (?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT (id) DO UPDATE SET name = excluded.name, "
        "kind = excluded.kind, visible = excluded.visible, opacity = excluded.opacity, "
        "source = excluded.source, info = excluded.info",
        (layer_id, name, kind, pos, int(visible), opacity, source, json.dumps(info)),
    )


def _statements(script: str) -> Iterator[str]:
    """The complete SQL statements of ``script``, one at a time (no implicit COMMIT, unlike
    ``executescript``, so a migration is one transaction)."""
    buf = ""
    for line in script.splitlines(keepends=True):
        if line.lstrip().startswith("--"):
            continue
        buf += line
        if sqlite3.complete_statement(buf):
            yield buf.strip()
            buf = ""
    if buf.strip():
        raise ValueError(f"incomplete SQL statement: {buf!r}")


def _traverse_rows(t: Traverse) -> list[tuple[Any, ...]]:
    n = len(t)
    cxy = t.corrected_xy if t.corrected_xy is not None else np.full((n, 2), np.nan)

    def opt(v: float) -> float | None:
        return None if not np.isfinite(v) else float(v)

    if not np.isfinite(t.xy).all():
        raise InputError("traverse has non-finite reported positions")
    return [
        (int(t.sol[i]), int(t.site[i]), int(t.drive[i]), float(t.xy[i, 0]), float(t.xy[i, 1]),
         opt(t.z[i]), opt(t.heading[i]), int(t.pairs[i]), opt(cxy[i, 0]), opt(cxy[i, 1]),
         json.dumps(t.props[i]) if t.props else None)
        for i in range(n)
    ]
