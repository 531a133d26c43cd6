"""`rovermap history`: list the corrections log, undo, redo, restore an earlier state."""

from __future__ import annotations

import getpass

import click

from .. import corrections
from .options import emit_json, handle_errors, json_option, main, open_project


def _print_event(e: dict[str, object]) -> None:
    def fmt(v: object) -> str:
        if not isinstance(v, list | tuple):
            return "-"
        return f"({v[0]:.3f}, {v[1]:.3f})"

    what = {"move": f"location {e['point']} {fmt(e['from'])} -> {fmt(e['to'])}",
            "reset": f"location {e['point']} correction removed",
            "restore": f"restored the state of version {e['target']}",
            "undo": "undo", "redo": "redo"}[str(e["kind"])]
    h = e.get("heading_deg")
    if isinstance(h, int | float):  # a move that also sets the rover's heading
        what += f" heading {h:.1f}°"
    if e.get("auto"):  # an accepted localization proposal (rovermap localize)
        what += " [auto]"
    click.echo(f"{e['id']:>6}  {e['ts']}  {e['user']:<12} {e['kind']:<8} {what}")


@main.command()
@click.option("--location", "point", type=int, default=None,
              help="Only the events of this location (traverse index).")
@click.option("--restore", "restore", type=int, default=None,
              help="Bring back the state right after this version (an event id; 0 = none).")
@click.option("--undo", "do_undo", is_flag=True, help="Undo the most recent edit.")
@click.option("--redo", "do_redo", is_flag=True, help="Redo the most recently undone edit.")
@click.option("--user", default=None, help="Who is acting (default: the login name).")
@json_option
@click.pass_context
@handle_errors
def history(ctx: click.Context, point: int | None, restore: int | None, do_undo: bool,
            do_redo: bool, user: str | None, as_json: bool) -> None:
    """List the corrections log (who, when, which location, from where to where)."""
    project = open_project(ctx, create=False)
    who = user or getpass.getuser()
    if restore is not None:
        ev = corrections.append(project, "restore", user=who, base_version=None, target=restore)
        click.echo(f"restored version {restore} as version {ev.id}")
    elif do_undo or do_redo:
        ev = corrections.append(project, "undo" if do_undo else "redo", user=who,
                                base_version=None)
        click.echo(f"{ev.kind} recorded as version {ev.id}")
    else:
        rows = corrections.history(project, point)
        if as_json:  # the listing as a JSON array, same order as the table
            emit_json(rows)
            return
        if not rows:
            click.echo("no corrections yet")
        for e in rows:
            _print_event(e)
