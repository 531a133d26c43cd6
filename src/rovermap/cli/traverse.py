"""`rovermap traverse add FILE` and `rovermap traverse update FILE`: import the rover path."""

from __future__ import annotations

import getpass
import shutil
from pathlib import Path

import click
import numpy as np
from tqdm import tqdm

from ..errors import InputError
from ..models import Traverse
from ..project import Project
from ..traverse import FORMATS, plan_update, read_traverse_with_site, take_rows
from ..traverse.locations import locations
from ..traverse.pds import apply_pairs, pairs_from_index
from ..traverse.reference import adopt, choose_points
from ..types import FrameConvention
from .options import (
    F,
    handle_errors,
    is_quiet,
    main,
    open_project,
    project_path,
    say,
    show_progress,
)

_SIDECARS = (".shx", ".dbf", ".prj", ".cpg", ".qix", ".sbn", ".sbx")


def _options(fn: F) -> F:
    fn = click.option("--format", "fmt", type=click.Choice(FORMATS, case_sensitive=False),
                      default=None, help="Force a reader (default: from the extension and "
                      "columns; the MER Analyst's Notebook table is detected by its columns).")(fn)
    fn = click.option("--convention", type=click.Choice(["enu", "mer"]), default="enu",
                      show_default=True,
                      help="Frame of local x/y/z columns: enu (x east, y north, z up) or mer "
                      "(MER site frame: +X north, +Y east, +Z down), converted once at import.")(fn)
    fn = click.option("--use-geometry", "positions", flag_value="geometry", default=None,
                      help="Where a vector file's feature geometry and its coordinate columns "
                      "disagree, use the geometry.")(fn)
    fn = click.option("--use-columns", "positions", flag_value="columns",
                      help="... use the coordinate columns (LON/LAT, CORRECTED_X/Y).")(fn)
    fn = click.option("--crs", default=None, metavar="CRS",
                      help="CRS of the positions for files that carry none: a PROJ string, WKT "
                      "or code, e.g. IAU_2015:49900 for Mars lon/lat.")(fn)
    return click.argument("file", type=click.Path(dir_okay=False, path_type=Path))(fn)


@main.group()
def traverse() -> None:
    """Import the rover traverse (reported positions, one row per site/drive)."""


def _read(project: Project, file: Path, crs: str | None, convention: FrameConvention,
          fmt: str | None, positions: str | None = None) -> Traverse:
    site = project.site
    notes: list[str] = []
    trav, new_site = read_traverse_with_site(file, site=site, crs=crs,
                                             convention=convention,
                                             fmt=fmt, positions=positions or "auto",
                                             notes=notes)
    for note in notes:
        if not is_quiet():
            click.echo(f"note: {note}", err=True)
    if site is None:
        project.set_site(new_site)
        say(f"created the site frame at lat {new_site.lat0:.6f}, "
            f"lon {new_site.lon0:.6f} (the traverse's first point)")
    return trav


def _keep_copy(project: Project, file: Path) -> None:
    """Copy the source file (and shapefile sidecars) into DATA/imports/traverse/."""
    dest = project.imports_dir / "traverse"
    dest.mkdir(parents=True, exist_ok=True)
    files = [file] + ([file.with_suffix(s) for s in _SIDECARS if file.with_suffix(s).exists()]
                      if file.suffix.lower() == ".shp" else [])
    for f in files:
        tmp = dest / f".{f.name}.tmp"
        shutil.copyfile(f, tmp)
        tmp.replace(dest / f.name)


def _summary(t: Traverse) -> str:
    parts = [f"{len(t)} points"]
    if (t.site >= 0).any():
        parts.append(f"sites {int(t.site[t.site >= 0].min())}..{int(t.site.max())}")
    if (t.sol >= 0).any():
        parts.append(f"sols {int(t.sol[t.sol >= 0].min())}..{int(t.sol.max())}")
    parts.append(f"{len(locations(t))} locations")
    if t.corrected_xy is not None:
        parts.append(f"{int(np.isfinite(t.corrected_xy).all(axis=1).sum())} with reference "
                     "corrected positions (the reference path layer; `rovermap traverse "
                     "adopt-reference` makes them corrections)")
    return ", ".join(parts)


@traverse.command("add")
@_options
@click.option("--replace", is_flag=True,
              help="Replace a traverse already in the project (its corrections refer to point "
              "numbers and may no longer fit).")
@click.pass_context
@handle_errors
def add(ctx: click.Context, file: Path, crs: str | None, convention: FrameConvention,
        fmt: str | None, replace: bool, positions: str | None) -> None:
    """Import FILE as the project's traverse (creates the site frame if there is none)."""
    root = project_path(ctx)
    fresh = not root.exists()
    project = open_project(ctx)
    try:
        if project.traverse() is not None and not replace:
            raise InputError(f"{project.root}: the project already has a traverse; use "
                             f"`rovermap traverse update {file}` for a new downlink, or "
                             "--replace")
        trav = _read(project, file, crs, convention, fmt, positions)
        project.set_traverse(trav)
        _keep_copy(project, file)
    except BaseException:
        if fresh:  # a failed first import leaves no empty project folder behind
            project.close()
            shutil.rmtree(root, ignore_errors=True)
        raise
    say(f"imported {_summary(trav)} from {file}")


@traverse.command("update")
@_options
@click.pass_context
@handle_errors
def update(ctx: click.Context, file: Path, crs: str | None, convention: FrameConvention,
           fmt: str | None, positions: str | None) -> None:
    """Append the new rows of a new downlink FILE; stored rows and corrections are kept.

    Rows are matched by (site, drive); the file may repeat the stored rows (a full re-export)
    or hold only new ones, but must not reorder or drop stored rows.
    """
    project = open_project(ctx)
    existing = project.traverse()
    trav = _read(project, file, crs, convention, fmt, positions)
    if existing is None:
        project.set_traverse(trav)
        _keep_copy(project, file)
        say(f"no traverse yet: imported {_summary(trav)} from {file}")
        return
    plan = plan_update(existing, trav, path=file)
    if plan.new_rows.size == 0:
        say(f"{file}: no new points ({plan.matched} already stored)")
        return
    new = take_rows(trav, plan.new_rows)
    relative = bool(trav.props) and "raw" in (trav.props or [{}])[0]
    if relative and plan.matched:
        # RAW paths are relative: continue from where the stored rows are
        shift = existing.xy[plan.matched_old[-1]] - trav.xy[plan.matched_new[-1]]
        new = Traverse(**{**new.__dict__, "xy": new.xy + shift})
    project.set_traverse(new, append=True)
    _keep_copy(project, file)
    msg = f"appended {_summary(new)} from {file} ({plan.matched} already stored"
    if plan.changed:
        msg += f"; {plan.changed} stored points differ by over 1 cm in the new file and were kept"
    say(msg + ")")


@traverse.command("adopt-reference")
@click.option("--sites", is_flag=True,
              help="Only the first location of each site (and the last location).")
@click.option("--every", type=int, default=None, metavar="N",
              help="Only every N-th location (and the last).")
@click.option("--user", default=None, help="Who is acting (default: the login name).")
@click.option("--dry-run", is_flag=True, help="Say which locations would move; change nothing.")
@click.pass_context
@handle_errors
def adopt_reference(ctx: click.Context, sites: bool, every: int | None, user: str | None,
                    dry_run: bool) -> None:
    """Turn the imported reference positions (e.g. the Analyst's Notebook CORRECTED_X/Y) into
    ordinary corrections: one logged, undoable move per location, by --user."""
    project = open_project(ctx, create=False)
    trav = project.traverse()
    if trav is None:
        raise InputError(f"{project.root}: no traverse yet (rovermap traverse add FILE)")
    products = [int(m["point"]) for m in project.mosaics()]
    points = choose_points(trav, sites=sites, every=every, products=products)
    if points.size == 0:
        raise InputError(f"{project.root}: no location has a reference position")
    if dry_run:
        say(f"would move {points.size} locations to their reference positions")
        return
    who = user or getpass.getuser()
    moved = 0
    last = None
    for ev in tqdm(adopt(project, points, user=who), total=int(points.size),
                   desc="adopting", unit="location", disable=not show_progress(ctx)):
        moved += 1
        last = ev.id
    say(f"moved {moved} of {points.size} locations to their reference positions as "
        f"{who}" + (f" (now version {last}; `rovermap history --undo` takes back the "
                    "last)" if last is not None else " (all were there already)"))


@traverse.command("pairs")
@click.argument("index", type=click.Path(dir_okay=False, path_type=Path))
@click.pass_context
@handle_errors
def pairs_cmd(ctx: click.Context, index: Path) -> None:
    """Count Navcam stereo pairs per site/drive in a PDS image index table (its .LBL, read
    with pdr) and store them: the locations become the drive ends with 3 or more pairs."""
    project = open_project(ctx, create=False)
    trav = project.traverse()
    if trav is None:
        raise InputError(f"{project.root}: no traverse yet (rovermap traverse add FILE)")
    if not ((trav.site >= 0) & (trav.drive >= 0)).any():
        raise InputError(f"{project.root}: the traverse has no site/drive numbers to match "
                         f"{index} against")
    counts = pairs_from_index(index)
    new, rows = apply_pairs(trav, counts)
    project.set_traverse(new)
    say(f"{index}: Navcam stereo pairs at {len(counts)} site/drives; {rows} traverse "
        f"points have pairs; {len(locations(new))} locations (3 or more pairs)")
