"""Who may ask what: the Host allow-list, write checks, accounts and roles, login.

:class:`Guard` is the outermost ASGI middleware; every request, tiles included, passes it:

1. ``Host`` must be in the allow-list (``--allowed-host``; default the bind address, localhost,
   127.0.0.1 and ::1), else 400: a DNS-rebinding page cannot read the site.
2. A write (any method but GET/HEAD/OPTIONS) needs ``Content-Type: application/json`` and an
   ``Origin`` (or, without one, a ``Referer``) naming this server, else 403: an HTML form or a
   script on another site cannot send one.  A request with ``Authorization: Bearer`` is not
   ambient (a browser never adds it by itself) and skips the Origin check.
3. With accounts, every request except the page's own files and the login endpoints needs a
   session cookie or a Bearer token (else 401), and a write needs the role its route asks for
   (:data:`WRITE_ROLES`, else 403).  Without accounts (only allowed on loopback, see
   :func:`check_exposure`) the one person at the keyboard is an admin named after the OS user.

The authenticated account is ``scope["rovermap.account"]`` (:func:`account`); it is the author
of every event.  A user name in a body or header is ignored.
"""

from __future__ import annotations

import asyncio
import getpass
import ipaddress
import json
import os
import re
import threading
import time
from collections.abc import Awaitable, Callable, MutableMapping
from http.cookies import SimpleCookie
from typing import Any
from urllib.parse import urlsplit

from starlette.requests import Request
from starlette.responses import JSONResponse, Response

from ..db import accounts
from ..db.accounts import Account, Role
from ..errors import RovermapError
from ..project import Project
from .errors import ForbiddenError
from .schema import Login, decode

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[..., Awaitable[None]]

COOKIE = "rovermap_session"
READ_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
PUBLIC = re.compile(r"^/(?:$|index\.html$|favicon\.ico$|src/|vendor/|assets/|"
                    r"api/(?:login|logout|me)$)")
"""Paths anyone may read, with or without an account: the page itself and the login API."""
WRITE_ROLES: tuple[tuple[re.Pattern[str], Role], ...] = (
    (re.compile(r"^/api/(?:login|logout)$"), "viewer"),
    (re.compile(r"^/api/restore$"), "admin"),
    (re.compile(r"^/api/layers(?:/|$)"), "admin"),
    (re.compile(r"^/api/users(?:/|$)"), "admin"),
)
"""The role a write needs, first match; every other write needs ``editor``."""
CACHE_SECONDS = float(os.environ.get("ROVERMAP_AUTH_CACHE_SECONDS", "5") or 5)
"""How long a credential lookup (and whether accounts exist) is trusted before re-reading, at
most: a server's poller also clears the lookups as soon as any server, or the CLI, ends a
session, removes an account or changes a password (:meth:`Guard.clear`)."""


class ExposureError(RovermapError):
    """The server would listen beyond this machine with nobody having to log in."""


def is_loopback(host: str) -> bool:
    """Whether the listen address ``host`` is reachable from this machine only.

    Examples
    --------
    >>> is_loopback("127.0.0.1"), is_loopback("localhost"), is_loopback("0.0.0.0")
    (True, True, False)
    """
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def check_exposure(host: str, project: Project) -> None:
    """Refuse to listen beyond loopback without accounts (anyone could edit, as anyone)."""
    if not is_loopback(host) and not accounts.has_accounts(project):
        raise ExposureError(
            f"refusing to listen on {host}: the project has no accounts, so anyone who can "
            f"reach this address could change the corrections. Add one first "
            f"(`rovermap users add NAME --role admin`), or listen on 127.0.0.1")


def default_hosts(bind: str, extra: tuple[str, ...] = ()) -> frozenset[str]:
    """The Host names accepted: the bind address, localhost, 127.0.0.1, ::1 and ``extra``."""
    names = {"localhost", "127.0.0.1", "::1", *(h.lower() for h in extra)}
    if bind not in ("0.0.0.0", "::", ""):
        names.add(bind.lower().strip("[]"))
    return frozenset(names)


def hostname(host: str) -> str:
    """``host`` of a ``Host`` header without its port.

    Examples
    --------
    >>> hostname("Example.org:8000"), hostname("[::1]:80"), hostname("127.0.0.1")
    ('example.org', '::1', '127.0.0.1')
    """
    host = host.strip().lower()
    if host.startswith("["):
        return host[1:host.find("]")] if "]" in host else host
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def account(request: Request) -> Account:
    """The account a request is made by (set by :class:`Guard`)."""
    acct = request.scope.get("rovermap.account")
    if not isinstance(acct, Account):
        raise RovermapError("request reached a handler without passing the guard")
    return acct


class Guard:
    """The outermost middleware: Host, Origin and Content-Type checks, authentication, roles."""

    def __init__(self, app: ASGIApp, project: Project, allowed_hosts: frozenset[str]) -> None:
        self.app = app
        self.project = project
        self.allowed_hosts = allowed_hosts
        self.local = Account(_os_user(), "admin")
        self._lock = threading.Lock()
        self._cache: dict[str, tuple[float, Account | None]] = {}
        self._accounts: tuple[float, bool] = (-float("inf"), False)

    def accounts_enabled(self) -> bool:
        at, value = self._accounts
        if time.monotonic() - at > CACHE_SECONDS:
            value = accounts.has_accounts(self.project)
            self._accounts = (time.monotonic(), value)
        return value

    def lookup(self, secret: str) -> Account | None:
        now = time.monotonic()
        with self._lock:
            hit = self._cache.get(secret)
        if hit is not None and now - hit[0] < CACHE_SECONDS:
            return hit[1]
        acct = accounts.lookup(self.project, secret)
        with self._lock:
            if len(self._cache) > 10_000:
                self._cache.clear()
            self._cache[secret] = (now, acct)
        return acct

    async def lookup_async(self, secret: str) -> Account | None:
        """:meth:`lookup` without blocking the event loop: a cache miss reads the database
        in a worker thread."""
        with self._lock:
            hit = self._cache.get(secret)
        if hit is not None and time.monotonic() - hit[0] < CACHE_SECONDS:
            return hit[1]
        return await asyncio.to_thread(self.lookup, secret)

    async def accounts_enabled_async(self) -> bool:
        """:meth:`accounts_enabled` without blocking the event loop."""
        at, value = self._accounts
        if time.monotonic() - at <= CACHE_SECONDS:
            return value
        return await asyncio.to_thread(self.accounts_enabled)

    def forget(self, secret: str) -> None:
        with self._lock:
            self._cache.pop(secret, None)

    def clear(self) -> None:
        """Forget every cached lookup, and whether accounts exist (the accounts changed)."""
        with self._lock:
            self._cache.clear()
            self._accounts = (-float("inf"), False)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1"): v.decode("latin-1") for k, v in scope["headers"]}
        host = headers.get("host", "")
        if hostname(host) not in self.allowed_hosts:
            await _reply(send, 400, f"Host {host[:100]!r} is not served here (allowed: "
                         f"{', '.join(sorted(self.allowed_hosts))}; see --allowed-host)")
            return
        method = scope.get("method", "GET")
        write = method not in READ_METHODS
        bearer = _bearer(headers.get("authorization", ""))
        if write:
            problem = _write_problem(headers, host, bearer is not None)
            if problem:
                await _reply(send, 403, problem)
                return
        path: str = scope.get("path", "/")
        if await self.accounts_enabled_async():
            secret = bearer if bearer is not None else _cookie(headers.get("cookie", ""))
            acct = await self.lookup_async(secret) if secret else None
            if acct is None and not PUBLIC.match(path):
                await _reply(send, 401, "log in first (POST /api/login, or an API token as "
                             "Authorization: Bearer)" if not secret else
                             "your session has ended or the token is not valid: log in again")
                return
        else:
            acct = self.local
        if write and acct is not None:
            need: Role = next((r for pat, r in WRITE_ROLES if pat.match(path)), "editor")
            if not acct.may(need):
                await _reply(send, 403, f"{acct.name} is a {acct.role}; this needs the "
                             f"{need} role")
                return
        scope["rovermap.account"] = acct
        scope["rovermap.guard"] = self
        await self.app(scope, receive, send)


def _os_user() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return "local"


def _bearer(value: str) -> str | None:
    scheme, _, token = value.partition(" ")
    return token.strip() or None if scheme.lower() == "bearer" else None


def _cookie(value: str) -> str | None:
    if not value:
        return None
    jar: SimpleCookie = SimpleCookie()
    try:
        jar.load(value)
    except Exception:  # a malformed Cookie header is no credential
        return None
    morsel = jar.get(COOKIE)
    return morsel.value if morsel is not None else None


def _write_problem(headers: dict[str, str], host: str, bearer: bool) -> str | None:
    ctype = headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype != "application/json":
        return (f"a write must be sent as Content-Type: application/json, not "
                f"{ctype[:60] or 'none'!r}")
    if bearer:
        return None
    origin = headers.get("origin")
    if origin is None or origin == "null":
        origin = headers.get("referer")
    if not origin:
        return "a write must come from this server's page (no Origin or Referer header)"
    netloc = urlsplit(origin).netloc.lower()
    if netloc != host.lower():
        return f"a write must come from this server's page, not from {origin[:100]!r}"
    return None


async def _reply(send: Send, status: int, message: str) -> None:
    body = json.dumps({"error": message}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()),
                            (b"cache-control", b"no-store")]})
    await send({"type": "http.response.body", "body": body})


# -- the login endpoints -----------------------------------------------------------------------
async def login(request: Request) -> JSONResponse:
    """``POST /api/login {"name", "password"}``: a session cookie, or 401 (429 when limited)."""
    from .app import read_body

    body = decode(await read_body(request), Login)
    client = request.client.host if request.client else "?"
    keys = (f"ip:{client}", f"user:{body.name}")
    project: Project = request.app.state.site.project
    # failures are counted in the database: one limit for every server (db/accounts.py)
    wait = await asyncio.to_thread(accounts.login_wait, project, keys)
    if wait > 0:
        return JSONResponse({"error": f"too many failed logins; try again in {wait:.0f} s"},
                            status_code=429, headers={"Retry-After": str(int(wait) + 1)})
    acct = await asyncio.to_thread(accounts.verify, project, body.name, body.password)
    if acct is None:
        await asyncio.to_thread(accounts.login_failed, project, keys)
        return JSONResponse({"error": "wrong name or password"}, status_code=401)
    secret = await asyncio.to_thread(accounts.new_session, project, acct.name)
    resp = JSONResponse({"name": acct.name, "role": acct.role})
    resp.set_cookie(COOKIE, secret, max_age=accounts.SESSION_SECONDS, path="/", httponly=True,
                    samesite="strict", secure=request.url.scheme == "https")
    return resp


async def logout(request: Request) -> JSONResponse:
    """``POST /api/logout``: end this session (its cookie is cleared)."""
    secret = request.cookies.get(COOKIE)
    if secret:
        guard = request.scope.get("rovermap.guard")
        if isinstance(guard, Guard):
            guard.forget(secret)
        accounts.end_session(request.app.state.site.project, secret)
    resp = JSONResponse({"ok": True})
    resp.delete_cookie(COOKIE, path="/", httponly=True, samesite="strict")
    return resp


def me(request: Request) -> JSONResponse:
    """``GET /api/me``: who this request is made by (``name`` null: not logged in)."""
    acct = request.scope.get("rovermap.account")
    guard = request.scope.get("rovermap.guard")
    enabled = isinstance(guard, Guard) and guard.accounts_enabled()
    if not isinstance(acct, Account):
        return JSONResponse({"name": None, "role": None, "accounts": enabled})
    return JSONResponse({"name": acct.name, "role": acct.role, "accounts": enabled})


def check(request: Request) -> Response:
    """``GET /api/auth``: 204 when the request is authenticated (the guard answered 401
    otherwise); nginx's ``auth_request`` asks it before serving a tile itself."""
    return Response(status_code=204)


def require(request: Request, role: Role) -> Account:
    """The request's account if it has ``role``; else :class:`ForbiddenError` (403)."""
    acct = account(request)
    if not acct.may(role):
        raise ForbiddenError(f"{acct.name} is a {acct.role}; this needs the {role} role")
    return acct
