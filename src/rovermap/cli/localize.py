"""`rovermap localize`: propose each Navcam location's position and heading from the basemap."""

from __future__ import annotations

import getpass
import json
import sys
from typing import Any

import click

from ..errors import InputError
from .options import handle_errors, main, open_project, show_progress

_KEYS = ("point", "x", "y", "heading_deg", "confidence", "confident")


def _points(project: Any, locations: tuple[str, ...]) -> list[int]:
    from ..navcam.batch import parse_location, point_of

    trav = project.traverse()
    if trav is None:
        raise InputError(f"{project.root}: the project has no traverse")
    return sorted({point_of(trav, parse_location(s)) for s in locations})


def _line(p: dict[str, Any]) -> str:
    verdict = "confident" if p["confident"] else "no confident match"
    extra = " (accepted)" if p.get("accepted") else ""
    return (f"location {p['point']:>6}: ({p['x']:.2f}, {p['y']:.2f}) heading "
            f"{p['heading_deg']:.2f} deg, confidence {p['confidence']:.2f}: {verdict}{extra}")


@main.command()
@click.argument("locations", nargs=-1)
@click.option("--all", "all_", is_flag=True, help="Every location that has a Navcam mosaic.")
@click.option("--json", "as_json", is_flag=True,
              help='Print a JSON list of {"point", "x", "y", "heading_deg", "confidence", '
              '"confident"}.')
@click.option("--accept-above", type=click.FloatRange(0.0, 1.0), default=None, metavar="C",
              help="Accept every new proposal with confidence >= C (an automatic correction).")
@click.option("--accept", "do_accept", is_flag=True,
              help="Accept the stored proposals of LOCATIONS instead of localizing.")
@click.option("--reject", "do_reject", is_flag=True,
              help="Reject (hide) the stored proposals of LOCATIONS instead of localizing.")
@click.option("--list", "do_list", is_flag=True, help="List the stored proposals.")
@click.option("--resume", is_flag=True,
              help="Skip locations that already have a proposal (continue a stopped --all).")
@click.option("--layer", "layer_id", default=None,
              help="Basemap layer to register against (default: the top-most image layer).")
@click.option("--scheduler", metavar="ADDRESS", default=None,
              help="Run on an existing Dask cluster (e.g. tcp://host:8786).")
@click.option("--workers", type=click.IntRange(min=0), default=None,
              help="Local Dask worker processes (0: in this process; default 2 with --all).")
@click.option("--user", default=None, help="Who accepts (default: the login name).")
@click.option("--progress/--no-progress", default=None,
              help="Progress bar (default: on a terminal).")
@click.pass_context
@handle_errors
def localize(ctx: click.Context, locations: tuple[str, ...], all_: bool, as_json: bool,
             accept_above: float | None, do_accept: bool, do_reject: bool, do_list: bool,
             resume: bool, layer_id: str | None, scheduler: str | None, workers: int | None,
             user: str | None, progress: bool | None) -> None:
    """Register each location's Navcam overhead image to the basemap: propose its position
    and heading with a confidence (issue 13).

    LOCATIONS are traverse indices or SITE:DRIVE.  Proposals are stored (the map shows them);
    --accept-above C, or --accept later, makes them ordinary corrections (logged, undoable,
    marked automatic).  Below the tool's own threshold a proposal says "no confident match".
    """
    from ..localize import run

    project = open_project(ctx, create=False)
    who = user or getpass.getuser()
    if sum((do_accept, do_reject, do_list)) > 1:
        raise InputError("--accept, --reject and --list exclude each other")
    if do_list:
        props = run.proposals(project)
        if as_json:
            click.echo(json.dumps(props))
        for q in [] if as_json else props:
            click.echo(f"{_line(q)} [{q['status']}]")
        return
    if all_ and locations:
        raise InputError("give LOCATIONS or --all, not both")
    if not all_ and not locations:
        raise InputError("name the LOCATIONS to localize, or --all")
    points = None if all_ else _points(project, locations)
    if do_accept or do_reject:
        targets = points if points is not None else [
            p["point"] for p in run.proposals(project, status="open")]
        for t in targets:
            if do_accept:
                ev = run.accept(project, t, user=who)
                click.echo(f"location {t}: proposal accepted as version {ev.id}")
            else:
                run.reject(project, t)
                click.echo(f"location {t}: proposal rejected")
        return
    nw = workers if workers is not None else (2 if all_ else 0)
    show = show_progress(ctx, progress is not False)  # a terminal, not -q
    props, failed = run.localize_points(
        project, points, layer_id=layer_id, accept_above=accept_above, user=who,
        force=not resume, scheduler=scheduler, workers=nw, progress=show)
    if as_json:
        click.echo(json.dumps([{k: p[k] for k in _KEYS} for p in props]))
    else:
        for p in props:
            click.echo(_line(p))
        n_ok = sum(p["confident"] for p in props)
        n_acc = sum(bool(p.get("accepted")) for p in props)
        click.echo(f"localize: {len(props)} proposal(s), {n_ok} confident, {n_acc} accepted, "
                   f"{len(failed)} failed")
    for point, reason in failed:
        click.echo(f"rovermap: error: location {point}: {reason}", err=True)
    if failed:
        sys.exit(1)
