"""Move a project's repository from its SQLite file into PostgreSQL (``rovermap db copy``)."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError
from ..project import DB_URL_FILE, SCHEMA_VERSION, Project
from . import postgres


def copy_to_postgres(root: Path, url: str, *, replace: bool = False,
                     switch: bool = True) -> dict[str, int]:
    """Copy every table of the project in ``root`` (its ``rovermap.sqlite``) to ``url``, in one
    transaction; return the rows copied per table.

    The target must hold no rovermap tables unless ``replace``.  With ``switch`` the project
    then points at ``url`` (``DATA/database-url``, mode 0600), so every later command and
    server uses it.
    """
    if not postgres.is_url(url):
        raise InputError(f"{url[:60]!r} is not a postgresql:// URL")
    src = Project(root, create=False, recover=False, db="sqlite")
    dst = postgres.Connection(url)
    counts: dict[str, int] = {}
    try:
        dst.begin_write()
        try:
            if postgres.has_schema(dst):
                if not replace:
                    raise InputError(f"{_safe(url)} already holds a rovermap project; "
                                     "pass --replace to overwrite it")
                postgres.drop_all(dst)
            postgres.create_schema(dst)
            for table in postgres.TABLES:
                cur = src.db.execute(f"SELECT * FROM {table}")
                cols = [d[0] for d in cur.description]
                rows = [tuple(r) for r in cur.fetchall()]
                if table == "meta":
                    rows = [r for r in rows if r[0] != "schema_version"]
                    rows.append(("schema_version", str(SCHEMA_VERSION)))
                if rows:
                    names = ", ".join(f'"{c}"' for c in cols)
                    marks = ", ".join("?" for _ in cols)
                    dst.executemany(f"INSERT INTO {table} ({names}) VALUES ({marks})", rows)
                counts[table] = len(rows)
            postgres.reset_identities(dst)
        except BaseException:
            dst.rollback()
            raise
        dst.commit_write()
    finally:
        dst.close()
        src.close()
    if switch:
        tmp = root / f".{DB_URL_FILE}.tmp-{os.getpid()}"
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(url + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, root / DB_URL_FILE)
    return counts


def _safe(url: str) -> str:
    """``url`` without its password (for messages)."""
    head, sep, tail = url.partition("@")
    if not sep or ":" not in head.split("//", 1)[-1]:
        return url
    scheme, _, cred = head.partition("//")
    return f"{scheme}//{cred.split(':', 1)[0]}:***@{tail}"
