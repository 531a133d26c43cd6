"""Accounts, roles, sessions and API tokens, stored in the project database.

Passwords are hashed with argon2id (argon2-cffi's defaults: RFC 9106 low-memory profile);
sessions and tokens are 256-bit random secrets of which only the SHA-256 is stored (a fast
hash is right for a secret with that much entropy; a stolen database yields no usable secret).

Roles are ordered: a ``viewer`` reads, an ``editor`` also corrects (move, reset, undo, redo),
an ``admin`` also restores, manages layers and accounts.
"""

from __future__ import annotations

import functools
import hashlib
import secrets
import time
from dataclasses import dataclass
from typing import Literal

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

from ..corrections import check_user
from ..errors import InputError, NotFoundError
from ..project import Project, bump_counter

Role = Literal["viewer", "editor", "admin"]
ROLES: tuple[Role, ...] = ("viewer", "editor", "admin")
SESSION_SECONDS = 12 * 3600

_hasher = PasswordHasher()


@functools.cache
def _dummy() -> str:
    """A hash to verify against for unknown names (same time as a real check); made on first
    use, not at import (every CLI start would pay ~0.2 s of argon2 for it)."""
    return _hasher.hash("not a password")


@dataclass(frozen=True)
class Account:
    name: str
    role: Role

    def may(self, role: Role) -> bool:
        """Whether this account has ``role`` or a higher one.

        Examples
        --------
        >>> Account("ann", "editor").may("viewer"), Account("ann", "editor").may("admin")
        (True, False)
        """
        return ROLES.index(self.role) >= ROLES.index(role)


def _role(role: str) -> Role:
    for r in ROLES:
        if r == role:
            return r
    raise InputError(f"unknown role {role!r} (viewer, editor or admin)")


def _digest(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


VERSION_KEY = "accounts_version"
"""The counter (``meta``) bumped by every change that can end a credential or the need for one:
a server's poller clears its cached lookups when it moves (``server/app.py``), so a logout,
a removed account or a new password on one server holds on every other at once."""


def version(project: Project) -> int:
    """The current :data:`VERSION_KEY` (0 before any account change)."""
    return int(project.get_meta(VERSION_KEY, 0))


def has_accounts(project: Project) -> bool:
    return project.db.execute("SELECT 1 FROM users LIMIT 1").fetchone() is not None


def add_user(project: Project, name: str, role: str, password: str) -> Account:
    """Create an account; :class:`InputError` if the name is taken."""
    name = check_user(name)
    r = _role(role)
    if len(password) < 8:
        raise InputError("the password must have at least 8 characters")
    h = _hasher.hash(password)
    with project.transaction() as db:
        if db.execute("SELECT 1 FROM users WHERE name = ?", (name,)).fetchone():
            raise InputError(f"there is already an account {name!r}")
        db.execute("INSERT INTO users (name, role, password_hash) VALUES (?, ?, ?)",
                   (name, r, h))
        bump_counter(db, VERSION_KEY)
    return Account(name, r)


def users(project: Project) -> list[dict[str, str]]:
    rows = project.db.execute("SELECT name, role, created FROM users ORDER BY name")
    return [{"name": n, "role": r, "created": c} for n, r, c in rows]


def remove_user(project: Project, name: str) -> None:
    """Delete an account with its sessions and tokens (events keep naming it)."""
    with project.transaction() as db:
        if db.execute("DELETE FROM users WHERE name = ?", (name,)).rowcount == 0:
            raise NotFoundError(f"no account {name!r}")
        bump_counter(db, VERSION_KEY)


def set_password(project: Project, name: str, password: str) -> None:
    """Change a password; every session of the account ends (its tokens stay)."""
    if len(password) < 8:
        raise InputError("the password must have at least 8 characters")
    h = _hasher.hash(password)
    with project.transaction() as db:
        if db.execute("UPDATE users SET password_hash = ? WHERE name = ?",
                      (h, name)).rowcount == 0:
            raise NotFoundError(f"no account {name!r}")
        db.execute("DELETE FROM credentials WHERE \"user\" = ? AND kind = 'session'", (name,))
        bump_counter(db, VERSION_KEY)


def verify(project: Project, name: str, password: str) -> Account | None:
    """The account if ``password`` is right, else None (same work for an unknown name)."""
    row = project.db.execute("SELECT role, password_hash FROM users WHERE name = ?",
                             (name,)).fetchone()
    try:
        _hasher.verify(_dummy() if row is None else row[1], password)
    except (VerificationError, InvalidHashError):
        return None
    return None if row is None else Account(name, _role(row[0]))


def _issue(project: Project, name: str, kind: str, expires: float | None) -> str:
    secret = secrets.token_urlsafe(32)
    with project.transaction() as db:
        if db.execute("SELECT 1 FROM users WHERE name = ?", (name,)).fetchone() is None:
            raise NotFoundError(f"no account {name!r}")
        db.execute("INSERT INTO credentials (hash, \"user\", kind, expires) VALUES (?, ?, ?, ?)",
                   (_digest(secret), name, kind, expires))
    return secret


def new_session(project: Project, name: str, seconds: float = SESSION_SECONDS) -> str:
    """A session secret for the cookie (stored hashed, expires after ``seconds``)."""
    return _issue(project, name, "session", time.time() + seconds)


def new_token(project: Project, name: str) -> str:
    """An API token for scripts (``Authorization: Bearer``); shown once, stored hashed."""
    return _issue(project, name, "token", None)


def lookup(project: Project, secret: str) -> Account | None:
    """The account a session or token belongs to, or None (unknown or expired)."""
    row = project.db.execute(
        "SELECT u.name, u.role, c.expires FROM credentials c JOIN users u ON u.name = c.\"user\" "
        "WHERE c.hash = ?", (_digest(secret),)).fetchone()
    if row is None or (row[2] is not None and row[2] < time.time()):
        return None
    return Account(row[0], _role(row[1]))


def end_session(project: Project, secret: str) -> None:
    with project.transaction() as db:
        db.execute("DELETE FROM credentials WHERE hash = ? AND kind = 'session'",
                   (_digest(secret),))
        db.execute("DELETE FROM credentials WHERE kind = 'session' AND expires < ?",
                   (time.time(),))
        bump_counter(db, VERSION_KEY)


# -- failed logins: one rate limit for every server of the project -----------------------------
LOGIN_LIMIT = 5
"""Failed logins allowed per key (client address, account name) in :data:`LOGIN_WINDOW`."""
LOGIN_WINDOW = 60.0
"""Seconds a failed login counts against its keys."""


def login_wait(project: Project, keys: tuple[str, ...], *, now: float | None = None) -> float:
    """Seconds until every key in ``keys`` may try to log in again (0: now).

    A key that has failed :data:`LOGIN_LIMIT` times within the last :data:`LOGIN_WINDOW`
    seconds waits until enough of those failures are older than the window.  The failures are
    rows of ``login_failures``, so the limit holds across every server process and host of the
    project (behind nginx, a second server is not a second set of attempts).
    """
    t = time.time() if now is None else now
    marks = ", ".join("?" * len(keys))
    times: dict[str, list[float]] = {}
    for key, at in project.db.execute(  # one read for every key
            f"SELECT key, at FROM login_failures WHERE key IN ({marks}) AND at > ? "
            "ORDER BY at", (*keys, t - LOGIN_WINDOW)).fetchall():
        times.setdefault(key, []).append(float(at))
    wait = 0.0
    for ats in times.values():
        if len(ats) >= LOGIN_LIMIT:
            oldest_that_counts = ats[len(ats) - LOGIN_LIMIT]
            wait = max(wait, LOGIN_WINDOW - (t - oldest_that_counts))
    return wait


def login_failed(project: Project, keys: tuple[str, ...], *, now: float | None = None) -> None:
    """Count a failed login against each of ``keys`` (and forget failures older than the
    window, so the table stays small)."""
    t = time.time() if now is None else now
    with project.transaction() as db:
        for key in keys:
            db.execute("INSERT INTO login_failures (key, at) VALUES (?, ?)", (key, t))
        db.execute("DELETE FROM login_failures WHERE at < ?", (t - LOGIN_WINDOW,))
