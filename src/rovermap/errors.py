"""One root exception; each subclass also inherits the matching built-in.

Callers can catch :class:`RovermapError` for everything rovermap raises on purpose, or the
built-in (``ValueError``, ``FileNotFoundError``, ...) they would catch anyway.  The server maps
these classes to HTTP status codes in one table (:mod:`rovermap.server.errors`); the CLI prints
the message and exits non-zero.
"""

from __future__ import annotations


class RovermapError(Exception):
    """Base class of every error rovermap raises on purpose."""


class InputError(RovermapError, ValueError):
    """A user-supplied file or value is malformed, of an unknown format or out of range.

    The message names the file (when there is one) and what is wrong with it.
    """


class InputNotFoundError(RovermapError, FileNotFoundError):
    """A path given by the user does not exist."""


class NotFoundError(RovermapError, KeyError):
    """A named object (layer, location, event) does not exist in the site."""

    def __str__(self) -> str:  # KeyError quotes its message; we do not want that.
        return str(self.args[0]) if self.args else ""


class ConflictError(RovermapError):
    """An edit was based on a stale version of the site; nothing was changed."""

    def __init__(self, message: str, *, current_version: int) -> None:
        super().__init__(message)
        self.current_version = current_version


class DiskSpaceError(RovermapError, OSError):
    """The output would not fit on the disk; nothing was written."""
