"""`rovermap places` (named targets and features) and `rovermap observations` (location
metadata: instrument observations and activity plans)."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import click

from ..errors import InputError
from ..models import Place
from ..places import read_location_meta, read_places
from ..project import Project
from .options import emit_json, handle_errors, json_option, main, open_project, say


@main.group()
def places() -> None:
    """Place names: science targets and named features drawn as labelled icons."""


@places.command("add")
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--crs", default=None,
              help="CRS of the file's coordinates (default: Mars lon/lat, or x/y site metres "
                   "in CSV). E.g. IAU_2015:49910 for Mars equirectangular clon 0.")
@click.option("--kind", default=None, help="Kind of places without a 'kind' attribute "
              "(default 'feature'), e.g. target.")
@click.option("--name-field", default=None,
              help="Attribute holding the name (default: name, target, label or title).")
@click.option("--replace", is_flag=True,
              help="Replace the project's places that have the name of one in FILE (else "
              "such a name is an error).")
@click.pass_context
@handle_errors
def places_add(ctx: click.Context, file: Path, crs: str | None, kind: str | None,
               name_field: str | None, replace: bool) -> None:
    """Add the places in FILE (GeoJSON, CSV, GeoPackage, Shapefile or KML).

    A place is the same as one in the project when it has the same name: adding FILE again
    (or another file naming the same places) is an error naming them, unless --replace,
    which replaces those places (and adds the new ones) in one transaction.
    """
    project = open_project(ctx, create=False)
    found = read_places(file, project.require_site(), crs, kind=kind, name_field=name_field)
    taken = sorted({p.name for p in project.places()} & {p.name for p in found})
    if taken and not replace:
        shown = ", ".join(repr(t) for t in taken[:5]) + (
            f" and {len(taken) - 5} more" if len(taken) > 5 else "")
        raise InputError(f"{file}: {len(taken)} of its places are already in the project "
                         f"({shown}): give --replace to replace them")
    n = _store(project, found, replace=taken)
    kinds = Counter(p.kind for p in found)
    say(f"{'replaced ' + str(len(taken)) + ' and ' if taken else ''}added "
        f"{n - len(taken)} places from {file} ("
        + ", ".join(f"{c} {k}" for k, c in sorted(kinds.items())) + ")", ctx)


def _store(project: Project, found: list[Place], *, replace: list[str]) -> int:
    """Insert ``found``, first deleting the places named in ``replace`` (one transaction)."""
    with project.transaction() as db:
        db.executemany("DELETE FROM places WHERE name = ?", [(n,) for n in replace])
        db.executemany(
            "INSERT INTO places (name, kind, x, y, props) VALUES (?, ?, ?, ?, ?)",
            [(p.name, p.kind, p.x, p.y, json.dumps(p.props)) for p in found])
    return len(found)


@places.command("list")
@json_option
@click.pass_context
@handle_errors
def places_list(ctx: click.Context, as_json: bool) -> None:
    """List the site's places with site metres and Mars lon/lat (--json: one array)."""
    project = open_project(ctx, create=False)
    site = project.require_site()
    rows = project.places()
    if not rows:
        if as_json:
            emit_json([])
        else:
            say("no places (add some with `rovermap places add FILE`)", ctx)
        return
    lon, lat = site.to_lonlat([p.x for p in rows], [p.y for p in rows])
    if as_json:
        emit_json([{"name": p.name, "kind": p.kind, "x": p.x, "y": p.y, "lon": float(lo),
                    "lat": float(la), "props": p.props}
                   for p, lo, la in zip(rows, lon, lat, strict=True)])
        return
    w = max(4, *(len(p.name) for p in rows))
    click.echo(f"{'name':<{w}}  {'kind':<10} {'x':>11} {'y':>11} {'lon':>13} {'lat':>12}")
    for p, lo, la in zip(rows, lon, lat, strict=True):
        click.echo(f"{p.name:<{w}}  {p.kind:<10} {p.x:11.3f} {p.y:11.3f} {float(lo):13.8f} "
                   f"{float(la):12.8f}")


@main.group()
def observations() -> None:
    """Location metadata: instrument observations and activity plans, keyed by site/drive."""


@observations.command("add")
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--kind", default=None,
              help="Kind of records without a 'kind' field, e.g. chemcam or plan.")
@click.option("--replace", is_flag=True,
              help="Replace the records of the same site, drive and kind (else a record "
              "already there is an error).")
@click.pass_context
@handle_errors
def observations_add(ctx: click.Context, file: Path, kind: str | None, replace: bool) -> None:
    """Attach the records in FILE (JSON list of objects or CSV with site, drive[, kind]).

    A record already in the project (same site, drive, kind and data: FILE added again) is
    an error unless --replace, which first removes the records of every site, drive and kind
    FILE has (a new export of the plans replaces the old), in one transaction.
    """
    project = open_project(ctx, create=False)
    items = read_location_meta(file, kind=kind)
    keys = sorted({(s, d, k) for s, d, k, _ in items})
    if not replace:
        have = {(s, d, r["kind"], json.dumps(r["data"], sort_keys=True))
                for s, d in {(s, d) for s, d, _ in keys} for r in project.location_meta(s, d)}
        dup = [(s, d, k) for s, d, k, v in items
               if (s, d, k, json.dumps(v, sort_keys=True)) in have]
        if dup:
            s0, d0, k0 = dup[0]
            raise InputError(f"{file}: {len(dup)} of its records are already in the project "
                             f"(e.g. site {s0} drive {d0}, {k0}): give --replace to replace "
                             "the records of their site, drive and kind")
    with project.transaction() as db:
        if replace:
            db.executemany("DELETE FROM location_meta WHERE site = ? AND drive = ? AND kind = ?",
                           keys)
        db.executemany("INSERT INTO location_meta (site, drive, kind, data) VALUES (?, ?, ?, ?)",
                       [(s, d, k, json.dumps(v)) for s, d, k, v in items])
    n = len(items)
    kinds = Counter(k for _, _, k, _ in items)
    msg = f"added {n} records from {file} (" + ", ".join(
        f"{c} {k}" for k, c in sorted(kinds.items())) + ")"
    trav = project.traverse()
    if trav is not None:
        known = set(zip(trav.site.tolist(), trav.drive.tolist(), strict=True))
        orphans = sum(1 for s, d, _, _ in items if (s, d) not in known)
        if orphans:
            msg += f"; {orphans} of them match no traverse point's site/drive"
    say(msg, ctx)


@observations.command("list")
@click.argument("site", type=int)
@click.argument("drive", type=int)
@json_option
@click.pass_context
@handle_errors
def observations_list(ctx: click.Context, site: int, drive: int, as_json: bool) -> None:
    """Print the records of location SITE/DRIVE, one JSON object per line (--json: one
    JSON array)."""
    project = open_project(ctx, create=False)
    recs = project.location_meta(site, drive)
    if as_json:
        emit_json(recs)
        return
    for rec in recs:
        click.echo(json.dumps(rec))
