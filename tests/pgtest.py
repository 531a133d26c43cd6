"""PostgreSQL for the tests of both backends: a throwaway schema per use.

The server is ``$ROVERMAP_TEST_PG`` (``.ci/run`` starts a cluster and sets it; it must then be
reachable, or the test fails).  Without it, a server on the default local socket is tried,
and the PostgreSQL cases skip, saying so, when there is none.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from urllib.parse import quote

import pytest

BACKENDS = ["sqlite", "postgresql"]


def _base() -> str | None:
    url = os.environ.get("ROVERMAP_TEST_PG")
    if url:
        return url
    import psycopg

    for guess in ("postgresql:///rovermap_test", "postgresql:///postgres"):
        with contextlib.suppress(psycopg.Error):
            psycopg.connect(guess, connect_timeout=2).close()
            return guess
    return None


@contextlib.contextmanager
def pg_url() -> Iterator[str]:
    """A URL whose tables live in a new, empty schema (dropped afterwards)."""
    import psycopg

    base = _base()
    if base is None:
        pytest.skip("no PostgreSQL server reachable on the local socket and ROVERMAP_TEST_PG "
                    "unset (.ci/run starts one)")
    schema = f"t_{uuid.uuid4().hex[:12]}"
    with psycopg.connect(base, autocommit=True) as conn:
        conn.execute(f"CREATE SCHEMA {schema}")
    sep = "&" if "?" in base else "?"
    try:
        yield f"{base}{sep}options={quote(f'-csearch_path={schema}')}"
    finally:
        with psycopg.connect(base, autocommit=True) as conn:
            conn.execute(f"DROP SCHEMA {schema} CASCADE")


@contextlib.contextmanager
def backend_env(backend: str) -> Iterator[str | None]:
    """``ROVERMAP_DB`` set to a fresh PostgreSQL schema (or unset for SQLite) meanwhile."""
    old = os.environ.pop("ROVERMAP_DB", None)
    try:
        if backend == "sqlite":
            yield None
        else:
            with pg_url() as url:
                os.environ["ROVERMAP_DB"] = url
                yield url
    finally:
        os.environ.pop("ROVERMAP_DB", None)
        if old is not None:
            os.environ["ROVERMAP_DB"] = old
