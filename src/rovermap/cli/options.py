"""Options and helpers shared by every command: ``--data``, ``-q``/``-v``, progress bars,
``--overwrite`` and ``--json`` conventions, error handling and exit codes.

Conventions (those of GDAL and rio):

- Progress bars only on a terminal: :func:`show_progress` is False when stderr is not a TTY
  (a log or a pipe) or with ``-q``.
- ``-q/--quiet`` prints errors only; ``-v/--verbose`` (repeatable) logs more (``rovermap``
  loggers at INFO, ``-vv`` DEBUG).  Messages for the user go through :func:`say`.
- An output file that exists is an error unless ``--overwrite`` (:func:`overwrite_option`,
  :func:`check_output`).
- Every listing has ``--json`` (:func:`json_option`, :func:`emit_json`): a JSON array on
  stdout, in the same order as the table, top layer first (as the browser lists layers).
- Exit codes (:data:`EXIT_CODES`): 0 success, 1 error (bad input, missing object, conflict;
  one line on stderr), 2 command-line usage error (click), 130 interrupted (Ctrl-C; nothing
  half-written is left).
"""

from __future__ import annotations

import functools
import json
import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, ParamSpec, TypeVar

import click

from ..errors import InputError, RovermapError
from ..project import Project, data_dir

F = TypeVar("F", bound=Callable[..., Any])
P = ParamSpec("P")
R = TypeVar("R")

EXIT_CODES = {0: "success", 1: "error: bad input, missing object or conflict (message on "
              "stderr)", 2: "command-line usage error", 130: "interrupted (Ctrl-C)"}


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.option(
    "--data", "data", type=click.Path(file_okay=False, path_type=Path), default=None,
    help="Project folder (one site). Default: $ROVERMAP_DATA or ./rovermap-data.",
)
@click.option("-q", "--quiet", is_flag=True, help="Print errors only (no progress, no summary).")
@click.option("-v", "--verbose", count=True, help="Log more (-v info, -vv debug).")
@click.version_option(package_name="rovermap")
@click.pass_context
def main(ctx: click.Context, data: Path | None, quiet: bool, verbose: int) -> None:
    """rovermap: map and localize a planetary rover on orbital imagery.

    Exit status: 0 success, 1 error, 2 usage error, 130 interrupted.
    """
    ctx.ensure_object(dict)
    ctx.obj["data"] = data_dir(data)
    ctx.obj["quiet"] = quiet
    ctx.obj["verbose"] = 0 if quiet else verbose
    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO)[min(verbose, 1)]
    if verbose >= 2:
        level = logging.DEBUG
    log = logging.getLogger("rovermap")
    if not any(isinstance(h, _Stderr) for h in log.handlers):
        handler = _Stderr()
        handler.setFormatter(logging.Formatter("rovermap: %(levelname)s: %(message)s"))
        log.addHandler(handler)
        log.propagate = False
    log.setLevel(level)


class _Stderr(logging.Handler):
    """Log records to whatever ``sys.stderr`` is at the time (click's test runner swaps it)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            click.echo(self.format(record), err=True)
        except Exception:
            self.handleError(record)


def _root_obj(ctx: click.Context | None) -> dict[str, Any]:
    c = ctx or click.get_current_context(silent=True)
    if c is None:
        return {}
    obj = c.find_root().obj
    return obj if isinstance(obj, dict) else {}


def is_quiet(ctx: click.Context | None = None) -> bool:
    """True with ``-q``."""
    return bool(_root_obj(ctx).get("quiet", False))


def verbosity(ctx: click.Context | None = None) -> int:
    """0 by default, 1 with ``-v``, 2 with ``-vv`` (0 with ``-q``)."""
    return int(_root_obj(ctx).get("verbose", 0))


def show_progress(ctx: click.Context | None = None, requested: bool = True) -> bool:
    """Whether to draw progress bars: asked for, not ``-q``, and stderr is a terminal.

    Pass the result as the library's ``progress=`` argument.
    """
    return requested and not is_quiet(ctx) and _isatty(sys.stderr)


def _isatty(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def say(message: str, ctx: click.Context | None = None) -> None:
    """A message for the user on stdout, unless ``-q``."""
    if not is_quiet(ctx):
        click.echo(message)


def overwrite_option(fn: F) -> F:
    """``--overwrite``: replace an output file that exists (else it is an error)."""
    return click.option("--overwrite", is_flag=True,
                        help="Replace the output file(s) if they exist.")(fn)


def check_output(path: Path, overwrite: bool) -> None:
    """Refuse to replace ``path`` unless ``overwrite``.

    Examples
    --------
    >>> check_output(Path("/nonexistent/x.tif"), False)
    >>> import tempfile
    >>> with tempfile.NamedTemporaryFile() as f:
    ...     check_output(Path(f.name), False)
    Traceback (most recent call last):
    ...
    rovermap.errors.InputError: ... exists: give --overwrite to replace it
    """
    if path.exists() and not overwrite:
        raise InputError(f"{path} exists: give --overwrite to replace it")
    if path.is_dir():
        raise InputError(f"{path} is a folder, not a file")


def json_option(fn: F) -> F:
    """``--json``: print the listing as a JSON array instead of a table."""
    return click.option("--json", "as_json", is_flag=True,
                        help="Print JSON (same order as the table).")(fn)


def emit_json(value: Any) -> None:
    """``value`` as indented JSON on stdout (always printed, also with ``-q``)."""
    click.echo(json.dumps(value, indent=2, default=str))


def project_path(ctx: click.Context) -> Path:
    """The project folder chosen by ``--data`` / ``ROVERMAP_DATA``."""
    return Path(ctx.find_root().obj["data"])


def open_project(ctx: click.Context, *, create: bool = True) -> Project:
    """Open (or create) the project folder chosen by ``--data`` / ``ROVERMAP_DATA``."""
    return Project(project_path(ctx), create=create)


def handle_errors(fn: Callable[P, R]) -> Callable[P, R]:
    """Turn :class:`RovermapError` into a one-line message on stderr and exit status 1."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return fn(*args, **kwargs)
        except RovermapError as exc:
            click.echo(f"rovermap: error: {exc}", err=True)
            sys.exit(1)
        except KeyboardInterrupt:
            click.echo("rovermap: interrupted; nothing half-written was left behind", err=True)
            sys.exit(130)

    return wrapper
