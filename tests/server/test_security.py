"""The team server's defences, run for real: Host allow-list, write checks, strict input,
accounts and roles, the exposure refusal, SSE replay."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from rovermap import corrections
from rovermap.project import Project
from tests.conftest import free_port, make_project, running_server
from tests.pgtest import BACKENDS, pg_url

PASSWORD = "correct horse battery"


@contextlib.contextmanager
def serving(data: Path, *args: str, env: dict[str, str] | None = None) -> Iterator[str]:
    """``rovermap serve`` that may need a login: ready when ``/api/me`` answers."""
    port = free_port()
    log = data.parent / f"server-auth-{port}.log"
    cmd = [sys.executable, "-m", "rovermap", "--data", str(data), "serve", "--port", str(port),
           "--workers", "1", *args]
    with open(log, "w") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                env=None if env is None else {**os.environ, **env})
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while True:
            assert proc.poll() is None, log.read_text()
            with contextlib.suppress(httpx.HTTPError):
                if httpx.get(f"{url}/api/me", timeout=1).status_code == 200:
                    break
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
        yield url
    finally:
        proc.terminate()
        proc.wait(10)


def write(url: str, path: str, body: object, method: str = "POST",
          **headers: str) -> httpx.Response:
    return httpx.request(method, url + path, json=body, headers={"Origin": url, **headers})


@pytest.fixture(scope="module")
def open_site(tmp_path_factory) -> Iterator[tuple[str, Path]]:
    root = tmp_path_factory.mktemp("open") / "site"
    p = make_project(root)
    p.add_layer("base", "Base", "image", {"kind": "image", "extent": [0, 0, 1, 1]})
    p.add_mosaic(9, "mosaic-9", "navcam/9/dem.tif", {"kind": "mosaic"})
    p.close()
    with running_server(root) as url:
        yield url, root


def test_foreign_host_is_refused(open_site):
    url, _ = open_site
    r = httpx.get(f"{url}/api/site", headers={"Host": "evil.example"})
    assert r.status_code == 400
    assert "not served here" in r.json()["error"]
    assert httpx.get(f"{url}/api/site", headers={"Host": "localhost:1"}).status_code == 200


@pytest.mark.parametrize("headers", [
    {"Origin": "http://evil.example", "Content-Type": "text/plain"},  # an HTML form's POST
    {"Origin": "http://evil.example", "Content-Type": "application/json"},
    {"Content-Type": "application/json"},  # no Origin, no Referer
    {"Referer": "http://evil.example/page", "Content-Type": "application/json"},
    {"Origin": "SELF", "Content-Type": "text/plain"},
    {"Origin": "SELF"},
])
def test_writes_from_elsewhere_are_403(open_site, headers):
    url, root = open_site
    before = corrections.version(Project(root))
    headers = {k: v.replace("SELF", url) for k, v in headers.items()}
    r = httpx.post(f"{url}/api/restore", content=json.dumps(
        {"version": 0, "base_version": before}), headers=headers)
    assert r.status_code == 403, r.text
    assert r.json()["error"]
    assert corrections.version(Project(root)) == before


def test_writes_from_the_page_pass(open_site):
    url, _ = open_site
    base = httpx.get(f"{url}/api/traverse").json()["version"]
    r = httpx.post(f"{url}/api/corrections", headers={"Referer": f"{url}/",
                                                       "Content-Type": "application/json"},
                   content=json.dumps({"point": 5, "x": 1.0, "y": 1.0, "base_version": base}))
    assert r.status_code == 200, r.text


def test_unknown_routes_and_methods_answer_json(open_site):
    url, _ = open_site
    r = httpx.get(f"{url}/api/nothing-here")
    assert r.status_code == 404 and "nothing at" in r.json()["error"]
    r = httpx.get(f"{url}/api/undo")
    assert r.status_code == 405 and "GET is not allowed" in r.json()["error"]
    assert httpx.get(f"{url}/vendor/.package-lock.json").status_code == 404
    assert httpx.get(f"{url}/vendor/typescript/package.json").status_code == 404


def test_the_five_500s_are_4xx(open_site):
    """Each once was a 500 (issue 11): now a 4xx with a JSON error, and nothing stored."""
    url, root = open_site
    base = httpx.get(f"{url}/api/traverse").json()["version"]
    huge = b'{"point": 3, "x": 1' + b"0" * 400 + b', "y": 0, "base_version": %d}' % base
    nested = b"[" * 30_000 + b"]" * 30_000
    cases = [
        ("POST", "/api/corrections", huge),  # OverflowError
        ("POST", "/api/corrections", nested),  # RecursionError
        ("POST", "/api/corrections",
         b'{"point": 3, "x": 1, "y": 0, "base_version": 0, "z": ' + nested + b"}"),
        ("PATCH", "/api/layers/base", b'{"position": 1e300}'),  # SQLite overflow
        ("PATCH", "/api/layers/base", b'{"position": 9223372036854775808}'),
        ("POST", f"/api/mosaics/{2**70}/order", b'{"where": "front"}'),  # SQLite overflow
        ("POST", "/api/corrections", b'{"point": "4", "x": 1, "y": 0, "base_version": %d}' % base),
        ("POST", "/api/corrections", b'{"point": 4, "x": "1", "y": 0, "base_version": %d}' % base),
        ("POST", "/api/corrections", b'{"point": 4, "x": 1, "y": 0, "base_version": -1}'),
        ("POST", "/api/corrections", b'{"point": 4, "x": 1e9, "y": 0, "base_version": 0}'),
        ("POST", "/api/restore", b'{"version": 0}'),
        ("POST", "/api/mosaics/9/order", b'{"where": "sideways"}'),
        ("POST", "/api/undo", b'{"base_version": 0, "extra": 1}'),
    ]
    for method, path, raw in cases:
        r = httpx.request(method, url + path, content=raw,
                          headers={"Origin": url, "Content-Type": "application/json"})
        assert 400 <= r.status_code < 500, (path, raw[:80], r.status_code, r.text)
        assert r.json()["error"], raw[:80]
    for path in (f"/api/locations/{2**70}", "/api/overlay?z=0&x=0&y=99999999999999999999",
                 "/api/locations/-1", "/api/locations/%E2%91%A0"):
        r = httpx.get(url + path)
        assert 400 <= r.status_code < 500, (path, r.text)
    p = Project(root)
    assert corrections.version(p) == base
    assert p.layer("base")["position"] >= 0


def test_a_user_name_in_a_header_or_body_is_ignored(open_site):
    url, _ = open_site
    base = httpx.get(f"{url}/api/traverse").json()["version"]
    r = write(url, "/api/corrections", {"point": 7, "x": 2.0, "y": 2.0, "base_version": base,
                                        "user": "alice\nbob"}, **{"X-Rovermap-User": "alice"})
    assert r.status_code == 200, r.text
    user = r.json()["event"]["user"]
    assert user not in ("alice", "alice\nbob") and "\n" not in user


def test_listening_on_the_network_without_accounts_refuses(tmp_path):
    make_project(tmp_path / "site").close()
    r = subprocess.run([sys.executable, "-m", "rovermap", "--data", str(tmp_path / "site"),
                        "serve", "--host", "0.0.0.0", "--port", str(free_port())],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1
    assert "refusing to listen on 0.0.0.0" in r.stderr and "users add" in r.stderr


@dataclass
class CliResult:
    returncode: int
    stdout: str
    stderr: str


def _users_cli(site: tuple[str, Path, str | None] | Path, *args: str,
               stdin: str = "") -> CliResult:
    """``rovermap users ...`` (in this process: the real command, without the start-up cost
    of a new interpreter on a loaded machine)."""
    from click.testing import CliRunner

    from rovermap.cli import main

    root, db = (site, None) if isinstance(site, Path) else (site[1], site[2])
    res = CliRunner().invoke(main, ["--data", str(root), "users", *args], input=stdin,
                             env={"ROVERMAP_DB": db or "sqlite", "COLUMNS": "200"})
    return CliResult(res.exit_code, res.stdout, res.stderr)


@pytest.fixture(scope="module", params=BACKENDS)
def team_site(request, tmp_path_factory) -> Iterator[tuple[str, Path, str | None]]:
    """A served project with three accounts, on each backend: (url, folder, database URL)."""
    with contextlib.ExitStack() as stack:
        root = tmp_path_factory.mktemp("team") / "site"
        db = _site(stack, request.param, root)
        for name, role in (("vera", "viewer"), ("eddie", "editor"), ("ada", "admin")):
            r = _users_cli((root.as_posix(), root, db), "add", name, "--role", role,
                           stdin=PASSWORD + "\n")
            assert r.returncode == 0, r.stderr
        url = stack.enter_context(serving(root, *(("--db", db) if db else ())))
        yield url, root, db


def _site(stack: contextlib.ExitStack, backend: str, root: Path) -> str | None:
    """``make_project``'s site at ``root`` on ``backend``; its database URL (None: SQLite)."""
    db = None if backend == "sqlite" else stack.enter_context(pg_url())
    if db is None:
        make_project(root).close()
    else:
        p = Project(root, db=db)
        _fill(p)
        p.close()
    return db


def _fill(p: Project) -> None:
    """``make_project``'s content in an already opened (PostgreSQL) project."""
    src = make_project(p.root.parent / "src-site")
    site = src.site
    assert site is not None
    p.set_site(site, name="Test site")
    trav = src.traverse()
    assert trav is not None
    p.set_traverse(trav)
    src.close()


def _login(url: str, name: str) -> httpx.Client:
    c = httpx.Client(base_url=url, headers={"Origin": url})
    r = c.post("/api/login", json={"name": name, "password": PASSWORD})
    assert r.status_code == 200, r.text
    return c


@pytest.mark.slow
def test_users_cli(team_site):
    _, root, db = team_site
    rows = json.loads(_users_cli(team_site, "list", "--json").stdout)
    assert [(r["name"], r["role"]) for r in rows] == [("ada", "admin"), ("eddie", "editor"),
                                                      ("vera", "viewer")]
    r = _users_cli(team_site, "add", "eddie", stdin=PASSWORD + "\n")
    assert r.returncode == 1 and "already an account" in r.stderr
    r = _users_cli(team_site, "add", "bad\x01name", stdin=PASSWORD + "\n")
    assert r.returncode == 1 and "control character" in r.stderr
    r = _users_cli(team_site, "add", "tiny", stdin="short\n")
    assert r.returncode == 1 and "at least 8" in r.stderr
    assert _users_cli(team_site, "remove", "nobody").returncode == 1
    stored = Project(root, db=db).db.execute("SELECT password_hash FROM users").fetchall()
    assert all(h[0].startswith("$argon2id$") and PASSWORD not in h[0] for h in stored)


def test_everything_but_the_page_needs_a_login(team_site):
    url, _, _ = team_site
    for path in ("/api/site", "/api/traverse", "/api/stream", "/tiles/x/0/0/0.webp"):
        r = httpx.get(url + path)
        assert r.status_code == 401, path
        assert "log in" in r.json()["error"]
    assert httpx.get(f"{url}/api/me").json() == {"name": None, "role": None, "accounts": True}


def test_login_sets_a_strict_cookie_and_roles_apply(team_site):
    url, root, db = team_site
    c = httpx.Client(base_url=url, headers={"Origin": url})
    r = c.post("/api/login", json={"name": "eddie", "password": PASSWORD})
    cookie = r.headers["set-cookie"].lower()
    assert "httponly" in cookie and "samesite=strict" in cookie and "secure" not in cookie
    assert c.get("/api/me").json()["role"] == "editor"
    base = c.get("/api/traverse").json()["version"]
    r = c.post("/api/corrections", json={"point": 3, "x": 1.0, "y": 1.0, "base_version": base,
                                         "user": "ada"})
    assert r.status_code == 200, r.text
    assert r.json()["event"]["user"] == "eddie"
    v = r.json()["version"]
    r = c.post("/api/restore", json={"version": 0, "base_version": v})
    assert r.status_code == 403 and "admin" in r.json()["error"]
    assert c.patch("/api/layers/x", json={"opacity": 0.5}).status_code == 403
    viewer = _login(url, "vera")
    r = viewer.post("/api/undo", json={"base_version": v})
    assert r.status_code == 403 and "vera is a viewer" in r.json()["error"]
    admin = _login(url, "ada")
    assert admin.post("/api/restore", json={"version": 0, "base_version": v}).status_code == 200
    assert c.post("/api/logout", json={}).status_code == 200
    assert c.get("/api/traverse").status_code == 401
    assert [e.user for e in corrections.events(Project(root, db=db))][-2:] == ["eddie", "ada"]


def _refused_soon(url: str, **kw: object) -> None:
    """Wait (30 s at most) until ``GET /api/traverse`` with ``kw`` is refused with a 401."""
    deadline = time.monotonic() + 30
    while httpx.get(f"{url}/api/traverse", **kw).status_code != 401:  # type: ignore[arg-type]
        assert time.monotonic() < deadline, f"{url} still accepts the credential"
        time.sleep(0.05)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_logout_holds_on_every_server_at_once(tmp_path, backend):
    """Two servers of one project, trusting a lookup for an hour: a logout on one, and an
    account removed by the CLI, are refused by the other as soon as its poller sees the
    accounts' counter move, not an hour later."""
    with contextlib.ExitStack() as stack:
        root = tmp_path / "site"
        db = _site(stack, backend, root)
        site = (root.as_posix(), root, db)
        for name in ("eddie", "ed2"):
            assert _users_cli(site, "add", name, "--role", "editor",
                              stdin=PASSWORD + "\n").returncode == 0
        args = ("--db", db) if db else ()
        env = {"ROVERMAP_AUTH_CACHE_SECONDS": "3600"}
        a = stack.enter_context(serving(root, *args, env=env))
        b = stack.enter_context(serving(root, *args, env=env))
        c = _login(a, "eddie")
        cookies = {"rovermap_session": c.cookies["rovermap_session"]}
        assert httpx.get(f"{b}/api/traverse", cookies=cookies).status_code == 200  # b keeps it
        assert c.post("/api/logout", json={}).status_code == 200
        _refused_soon(b, cookies=cookies)

        token = _users_cli(site, "token", "ed2").stdout.strip()
        h = {"Authorization": f"Bearer {token}"}
        assert httpx.get(f"{b}/api/traverse", headers=h).status_code == 200
        assert _users_cli(site, "remove", "ed2").returncode == 0
        _refused_soon(b, headers=h)
        _refused_soon(a, headers=h)


def test_tokens_need_no_origin(team_site):
    url, _, _ = team_site
    token = _users_cli(team_site, "token", "eddie").stdout.strip()
    h = {"Authorization": f"Bearer {token}"}
    base = httpx.get(f"{url}/api/traverse", headers=h).json()["version"]
    r = httpx.post(f"{url}/api/corrections", headers=h,
                   json={"point": 4, "x": 1.0, "y": 2.0, "base_version": base})
    assert r.status_code == 200, r.text
    assert r.json()["event"]["user"] == "eddie"
    bad = httpx.get(f"{url}/api/traverse", headers={"Authorization": "Bearer nope"})
    assert bad.status_code == 401


def test_logins_are_rate_limited(team_site):
    url, _, _ = team_site
    c = httpx.Client(base_url=url, headers={"Origin": url})
    codes = [c.post("/api/login", json={"name": "ada", "password": "wrong password"}).status_code
             for _ in range(7)]
    assert codes[:5] == [401] * 5 and codes[5:] == [429, 429]
    r = c.post("/api/login", json={"name": "ada", "password": PASSWORD})
    assert r.status_code == 429 and "Retry-After" in r.headers


def _read_stream(url: str, n: int, headers: dict[str, str], out: list[tuple[str, dict]],
                 ready: threading.Event) -> None:
    with httpx.stream("GET", f"{url}/api/stream", headers=headers, timeout=10) as r:
        ready.set()
        eid = ""
        for line in r.iter_lines():
            if line.startswith("id:"):
                eid = line[3:].strip()
            elif line.startswith("data:"):
                out.append((eid, json.loads(line[5:])))
                if len(out) >= n:
                    return


def test_sse_replays_exactly_what_was_missed(open_site):
    url, _ = open_site
    first: list[tuple[str, dict]] = []
    ready = threading.Event()
    _read_stream(url, 1, {}, first, ready)
    last_id, hello = first[0]
    assert last_id.split(".")[0] == str(hello["version"])
    v = hello["version"]
    made = []
    for i in range(3):  # while nobody listens
        r = write(url, "/api/corrections", {"point": 20 + i, "x": 1.0 * i, "y": 0.0,
                                            "base_version": v})
        v = r.json()["version"]
        made.append(v)
    got: list[tuple[str, dict]] = []
    ready = threading.Event()
    t = threading.Thread(target=_read_stream,
                         args=(url, 4, {"Last-Event-ID": last_id}, got, ready), daemon=True)
    t.start()
    assert ready.wait(10)
    r = write(url, "/api/corrections", {"point": 30, "x": 5.0, "y": 5.0, "base_version": v})
    made.append(r.json()["version"])
    t.join(10)
    assert [d["event"]["id"] for _, d in got] == made
    assert [d["event"]["point"] for _, d in got] == [20, 21, 22, 30]
    assert len({eid for eid, _ in got}) == 4
