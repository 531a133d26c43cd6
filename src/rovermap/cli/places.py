"""`rovermap places` (named targets and features) and `rovermap observations` (location
metadata: instrument observations and activity plans)."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import click

from ..places import read_location_meta, read_places
from .options import handle_errors, main, open_project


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
@click.pass_context
@handle_errors
def places_add(ctx: click.Context, file: Path, crs: str | None, kind: str | None,
               name_field: str | None) -> None:
    """Add the places in FILE (GeoJSON, CSV, GeoPackage, Shapefile or KML)."""
    project = open_project(ctx, create=False)
    found = read_places(file, project.require_site(), crs, kind=kind, name_field=name_field)
    n = project.add_places(found)
    kinds = Counter(p.kind for p in found)
    click.echo(f"added {n} places from {file} ("
               + ", ".join(f"{c} {k}" for k, c in sorted(kinds.items())) + ")")


@places.command("list")
@click.option("--json", "as_json", is_flag=True, help="One JSON object per line.")
@click.pass_context
@handle_errors
def places_list(ctx: click.Context, as_json: bool) -> None:
    """List the site's places with site metres and Mars lon/lat."""
    project = open_project(ctx, create=False)
    site = project.require_site()
    rows = project.places()
    if not rows:
        click.echo("no places (add some with `rovermap places add FILE`)", err=True)
        return
    lon, lat = site.to_lonlat([p.x for p in rows], [p.y for p in rows])
    if not as_json:
        w = max(4, *(len(p.name) for p in rows))
        click.echo(f"{'name':<{w}}  {'kind':<10} {'x':>11} {'y':>11} {'lon':>13} {'lat':>12}")
    for p, lo, la in zip(rows, lon, lat, strict=True):
        if as_json:
            click.echo(json.dumps({"name": p.name, "kind": p.kind, "x": p.x, "y": p.y,
                                   "lon": float(lo), "lat": float(la), "props": p.props}))
        else:
            click.echo(f"{p.name:<{w}}  {p.kind:<10} {p.x:11.3f} {p.y:11.3f} {float(lo):13.8f} "
                       f"{float(la):12.8f}")


@main.group()
def observations() -> None:
    """Location metadata: instrument observations and activity plans, keyed by site/drive."""


@observations.command("add")
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--kind", default=None,
              help="Kind of records without a 'kind' field, e.g. chemcam or plan.")
@click.pass_context
@handle_errors
def observations_add(ctx: click.Context, file: Path, kind: str | None) -> None:
    """Attach the records in FILE (JSON list of objects or CSV with site, drive[, kind])."""
    project = open_project(ctx, create=False)
    items = read_location_meta(file, kind=kind)
    n = project.add_location_meta(items)
    kinds = Counter(k for _, _, k, _ in items)
    msg = f"added {n} records from {file} (" + ", ".join(
        f"{c} {k}" for k, c in sorted(kinds.items())) + ")"
    trav = project.traverse()
    if trav is not None:
        known = set(zip(trav.site.tolist(), trav.drive.tolist(), strict=True))
        orphans = sum(1 for s, d, _, _ in items if (s, d) not in known)
        if orphans:
            msg += f"; {orphans} of them match no traverse point's site/drive"
    click.echo(msg)


@observations.command("list")
@click.argument("site", type=int)
@click.argument("drive", type=int)
@click.pass_context
@handle_errors
def observations_list(ctx: click.Context, site: int, drive: int) -> None:
    """Print the records of location SITE/DRIVE, one JSON object per line."""
    project = open_project(ctx, create=False)
    for rec in project.location_meta(site, drive):
        click.echo(json.dumps(rec))
