"""`rovermap db`: where the project's repository lives (SQLite file or PostgreSQL)."""

from __future__ import annotations

import click

from .options import handle_errors, main, project_path


@main.group("db")
def db() -> None:
    """The project's database: SQLite (default, DATA/rovermap.sqlite) or PostgreSQL."""


@db.command("copy")
@click.option("--to", "url", required=True, metavar="URL",
              help="The PostgreSQL database (postgresql://user@host/dbname).")
@click.option("--replace", is_flag=True, help="Overwrite a rovermap project already there.")
@click.option("--no-switch", is_flag=True,
              help="Copy only; keep using the SQLite file (default: the project then uses the "
                   "copy, recorded in DATA/database-url).")
@click.pass_context
@handle_errors
def copy(ctx: click.Context, url: str, replace: bool, no_switch: bool) -> None:
    """Copy the corrections log, versions, layers, traverse and accounts to PostgreSQL, so
    several `rovermap serve` processes (on one host or several) share one state."""
    from ..db.copy import _safe, copy_to_postgres

    counts = copy_to_postgres(project_path(ctx), url, replace=replace, switch=not no_switch)
    click.echo(f"copied to {_safe(url)}: " + ", ".join(f"{t} {n}" for t, n in counts.items()))
    if not no_switch:
        click.echo("the project now uses it (DATA/database-url); tiles stay in the folder")
