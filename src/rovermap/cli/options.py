"""Options and helpers shared by every command (the global ``--data`` option, error handling)."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import click

from ..errors import RovermapError
from ..project import Project, data_dir

F = TypeVar("F", bound=Callable[..., Any])


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.option(
    "--data", "data", type=click.Path(file_okay=False, path_type=Path), default=None,
    help="Project folder (one site). Default: $ROVERMAP_DATA or ./rovermap-data.",
)
@click.version_option(package_name="rovermap")
@click.pass_context
def main(ctx: click.Context, data: Path | None) -> None:
    """rovermap: map and localize a planetary rover on orbital imagery."""
    ctx.ensure_object(dict)
    ctx.obj["data"] = data_dir(data)


def project_path(ctx: click.Context) -> Path:
    """The project folder chosen by ``--data`` / ``ROVERMAP_DATA``."""
    return Path(ctx.find_root().obj["data"])


def open_project(ctx: click.Context, *, create: bool = True) -> Project:
    """Open (or create) the project folder chosen by ``--data`` / ``ROVERMAP_DATA``."""
    return Project(project_path(ctx), create=create)


def handle_errors(fn: F) -> F:
    """Turn :class:`RovermapError` into a one-line message on stderr and exit status 1."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except RovermapError as exc:
            click.echo(f"rovermap: error: {exc}", err=True)
            sys.exit(1)
        except KeyboardInterrupt:
            click.echo("rovermap: interrupted; nothing half-written was left behind", err=True)
            sys.exit(130)

    return wrapper  # type: ignore[return-value]
