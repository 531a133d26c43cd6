"""`rovermap navcam add PATH...`: Navcam DEMs, overhead images and their pyramids (III.A)."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..errors import InputError
from ..navcam.batch import parse_location, run_batch
from .options import handle_errors, main, open_project, say, show_progress


@main.group()
def navcam() -> None:
    """Navcam stereo point clouds: per-location DEM, overhead image and map mosaic."""


@navcam.command("add")
@click.argument("paths", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--scheduler", metavar="ADDRESS", default=None,
              help="Run on an existing Dask cluster (e.g. tcp://host:8786) instead of a "
              "local one.")
@click.option("--workers", type=click.IntRange(min=0), default=2, show_default=True,
              help="Worker processes of the local Dask cluster (0: build in this process).")
@click.option("--location", "location", metavar="SITE:DRIVE", default=None,
              help="Every dataset belongs to this traverse location (SITE:DRIVE or a point "
              "index).")
@click.option("--point-by-name", is_flag=True,
              help="Take the traverse row from the file names' _p<INDEX> part.")
@click.option("--force", is_flag=True,
              help="Rebuild locations that are already done (a new build: new tile URLs).")
@click.option("--progress/--no-progress", default=True, show_default=True,
              help="Show a progress bar (only ever on a terminal, never with -q).")
@click.pass_context
@handle_errors
def add(ctx: click.Context, paths: tuple[Path, ...], scheduler: str | None, workers: int,
        location: str | None, point_by_name: bool, force: bool, progress: bool) -> None:
    """Build a DEM + overhead image + tile pyramid for every location under PATHS.

    PATHS are point-cloud files (PDS3 XYZ .IMG, .npz, .ply, .las, .laz) or folders searched
    recursively.  A dataset's location comes from --location, a sidecar <file>.json
    ({"site": S, "drive": D} or {"point": P}), --point-by-name (_p<INDEX>), the name's
    _s<SITE>d<DRIVE> part, the PDS label's ROVER_MOTION_COUNTER or a MER product name.
    Locations already built from the same files are skipped; a location already built from
    other files is an error unless --force (rebuild it); a bad file is reported and the batch
    goes on (exit status 1 at the end).
    """
    if location is not None and point_by_name:
        raise InputError("--location and --point-by-name exclude each other")
    loc = parse_location(location) if location is not None else None
    project = open_project(ctx, create=False)
    res = run_batch(project, list(paths), scheduler=scheduler, workers=workers, location=loc,
                    point_by_name=point_by_name, force=force,
                    progress=show_progress(ctx, progress))
    for name, reason in res.failed:
        click.echo(f"rovermap: error: {name}: {reason}" if not reason.startswith(name)
                   else f"rovermap: error: {reason}", err=True)
    say(f"navcam: {len(res.built)} location(s) built, {len(res.skipped)} already done, "
        f"{len(res.failed)} failed", ctx)
    if res.failed:
        sys.exit(1)
