"""`rovermap traverse add FILE` and `rovermap traverse update FILE`: import the rover path."""

from __future__ import annotations

import shutil
from pathlib import Path

import click
import numpy as np

from ..errors import InputError
from ..models import Traverse
from ..project import Project
from ..traverse import FORMATS, plan_update, read_traverse_with_site, take_rows
from .options import handle_errors, main, open_project

_SIDECARS = (".shx", ".dbf", ".prj", ".cpg", ".qix", ".sbn", ".sbx")


def _options(fn):  # type: ignore[no-untyped-def]
    fn = click.option("--format", "fmt", type=click.Choice(FORMATS, case_sensitive=False),
                      default=None, help="Force a reader (default: from the extension and "
                      "columns; the MER Analyst's Notebook table is detected by its columns).")(fn)
    fn = click.option("--convention", type=click.Choice(["enu", "mer"]), default="enu",
                      show_default=True,
                      help="Frame of local x/y/z columns: enu (x east, y north, z up) or mer "
                      "(MER site frame: +X north, +Y east, +Z down), converted once at import.")(fn)
    fn = click.option("--crs", default=None, metavar="CRS",
                      help="CRS of the positions for files that carry none: a PROJ string, WKT "
                      "or code, e.g. IAU_2015:49900 for Mars lon/lat.")(fn)
    return click.argument("file", type=click.Path(dir_okay=False, path_type=Path))(fn)


@main.group()
def traverse() -> None:
    """Import the rover traverse (reported positions, one row per site/drive)."""


def _read(project: Project, file: Path, crs: str | None, convention: str,
          fmt: str | None) -> Traverse:
    site = project.site
    trav, new_site = read_traverse_with_site(file, site=site, crs=crs,
                                             convention=convention,  # type: ignore[arg-type]
                                             fmt=fmt)
    if site is None:
        project.set_site(new_site)
        click.echo(f"created the site frame at lat {new_site.lat0:.6f}, "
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
    if t.corrected_xy is not None:
        parts.append(f"{int(np.isfinite(t.corrected_xy).all(axis=1).sum())} with reference "
                     "corrected positions")
    return ", ".join(parts)


@traverse.command("add")
@_options
@click.option("--replace", is_flag=True,
              help="Replace a traverse already in the project (its corrections refer to point "
              "numbers and may no longer fit).")
@click.pass_context
@handle_errors
def add(ctx: click.Context, file: Path, crs: str | None, convention: str, fmt: str | None,
        replace: bool) -> None:
    """Import FILE as the project's traverse (creates the site frame if there is none)."""
    project = open_project(ctx)
    if project.traverse() is not None and not replace:
        raise InputError(f"{project.root}: the project already has a traverse; use "
                         f"`rovermap traverse update {file}` for a new downlink, or --replace")
    trav = _read(project, file, crs, convention, fmt)
    project.set_traverse(trav)
    _keep_copy(project, file)
    click.echo(f"imported {_summary(trav)} from {file}")


@traverse.command("update")
@_options
@click.pass_context
@handle_errors
def update(ctx: click.Context, file: Path, crs: str | None, convention: str,
           fmt: str | None) -> None:
    """Append the new rows of a new downlink FILE; stored rows and corrections are kept.

    Rows are matched by (site, drive); the file may repeat the stored rows (a full re-export)
    or hold only new ones, but must not reorder or drop stored rows.
    """
    project = open_project(ctx)
    existing = project.traverse()
    trav = _read(project, file, crs, convention, fmt)
    if existing is None:
        project.set_traverse(trav)
        _keep_copy(project, file)
        click.echo(f"no traverse yet: imported {_summary(trav)} from {file}")
        return
    plan = plan_update(existing, trav, path=file)
    if plan.new_rows.size == 0:
        click.echo(f"{file}: no new points ({plan.matched} already stored)")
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
    click.echo(msg + ")")
