"""`rovermap export`: the corrected (or reported) traverse as KML, GeoJSON, GeoPackage or CSV."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..errors import InputError
from ..export import (
    FORMATS,
    collect,
    default_filename,
    export_bytes,
    format_from_path,
    write_export,
)
from .options import handle_errors, main, open_project


@main.command("export")
@click.option("--format", "-f", "fmt", type=click.Choice(list(FORMATS), case_sensitive=False),
              default=None, help="Output format (default: from the -o extension).")
@click.option("--original", is_flag=True,
              help="Write the reported traverse instead of the corrected one.")
@click.option("--locations-only", is_flag=True,
              help="Only the Navcam locations (pairs >= 3): no line, and in CSV no other rows.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Output file ('-' for stdout). Default: <site>-traverse-<which>.<ext> here.")
@click.pass_context
@handle_errors
def export_cmd(ctx: click.Context, fmt: str | None, original: bool, locations_only: bool,
               output: Path | None) -> None:
    """Export the traverse and its Navcam locations in Mars lon/lat (IAU_2015:49900).

    KML opens in Google Earth's Mars mode; GeoPackage has layers 'traverse' and 'locations';
    GeoJSON names the Mars CRS in a top-level "crs" member; CSV has one row per point.
    """
    if fmt is None:
        if output is None or str(output) == "-":
            raise InputError("give --format (kml, geojson, gpkg or csv) or an -o file name "
                             "with one of their extensions")
        fmt = format_from_path(output)
    fmt = fmt.lower()
    project = open_project(ctx, create=False)
    if output is not None and str(output) == "-":
        body, _, _ = export_bytes(project, fmt, original=original,
                                  locations_only=locations_only)
        sys.stdout.buffer.write(body)
        sys.stdout.buffer.flush()
        return
    data = collect(project, original=original, locations_only=locations_only)
    if output is None:
        output = Path(default_filename(data, fmt))
    out = write_export(data, output, fmt)
    click.echo(f"wrote {out} ({fmt}, {'reported' if original else 'corrected'} traverse)",
               err=True)
