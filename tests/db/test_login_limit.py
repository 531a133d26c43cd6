"""Failed logins are counted in the database, so the rate limit holds across every server of
a project (two `rovermap serve` behind nginx are not twice the attempts), on both backends;
PostgreSQL schemas are upgraded in place like SQLite's."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from rovermap.db import accounts, postgres
from rovermap.project import SCHEMA_VERSION, Project
from tests.conftest import make_project, running_server
from tests.pgtest import BACKENDS, backend_env, pg_url


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_limit_is_shared_by_two_servers_and_expires(tmp_path: Path, backend: str) -> None:
    with backend_env(backend):
        root = tmp_path / "site"
        make_project(root, n=5).close()
        a, b = Project(root), Project(root)  # two server processes' repositories
        keys = ("ip:10.0.0.9", "user:ada")
        t = 1_000_000.0
        for i in range(accounts.LOGIN_LIMIT - 1):
            accounts.login_failed(a if i % 2 else b, keys, now=t + i)
        assert accounts.login_wait(a, keys, now=t + 10) == 0
        accounts.login_failed(b, keys, now=t + 10)
        # the 5th failure, made through the other server, limits both
        assert accounts.login_wait(a, keys, now=t + 11) == pytest.approx(
            accounts.LOGIN_WINDOW - 11)
        assert accounts.login_wait(b, ("user:ada",), now=t + 11) > 0
        assert accounts.login_wait(a, ("user:bob", "ip:10.0.0.8"), now=t + 11) == 0
        # once the oldest failure is older than the window, one more attempt is allowed
        assert accounts.login_wait(a, keys, now=t + accounts.LOGIN_WINDOW + 0.5) == 0
        accounts.login_failed(a, keys, now=t + 200)  # and the old rows are forgotten
        n = a.db.execute("SELECT COUNT(*) FROM login_failures").fetchone()[0]
        assert n == len(keys)
        a.close()
        b.close()


def test_two_server_processes_share_one_limit(tmp_path: Path) -> None:
    root = tmp_path / "site"
    p = make_project(root, n=5)
    accounts.add_user(p, "ada", "admin", "a good password")
    p.close()
    with running_server(root, log=tmp_path / "a.log") as a, \
            running_server(root, log=tmp_path / "b.log") as b:
        codes = []
        for i in range(accounts.LOGIN_LIMIT + 1):
            url = (a, b)[i % 2]
            codes.append(httpx.post(f"{url}/api/login", headers={"Origin": url}, json={
                "name": "ada", "password": "wrong password"}).status_code)
        assert codes == [401] * accounts.LOGIN_LIMIT + [429]
        r = httpx.post(f"{a}/api/login", headers={"Origin": a},
                       json={"name": "ada", "password": "a good password"})
        assert r.status_code == 429 and int(r.headers["Retry-After"]) > 0


def test_a_postgresql_schema_at_version_2_is_upgraded(tmp_path: Path) -> None:
    with pg_url() as url:
        conn = postgres.Connection(url)
        conn.begin_write()
        for stmt in postgres.SCHEMA.split(";"):  # what session 5 created
            if stmt.strip():
                conn.raw.execute(stmt)
        conn.execute("INSERT INTO meta (key, value) VALUES ('schema_version', ?)",
                     (str(postgres.BASE_VERSION),))
        conn.commit_write()
        conn.close()
        p = Project(tmp_path / "site", create=True, db=url)
        assert p.schema_version == SCHEMA_VERSION == postgres.VERSION
        accounts.login_failed(p, ("user:x",))
        assert accounts.login_wait(p, ("user:x",)) == 0
        p.close()
