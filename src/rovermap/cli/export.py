"""`rovermap export`: the corrected (or reported) traverse as KML, GeoJSON, GeoPackage or CSV."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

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
from .options import check_output, handle_errors, is_quiet, main, open_project, overwrite_option


@main.command("export")
@click.option("--format", "-f", "fmt", type=click.Choice(list(FORMATS), case_sensitive=False),
              default=None, help="Output format (default: from the -o extension).")
@click.option("--original", is_flag=True,
              help="Write the reported traverse instead of the corrected one.")
@click.option("--locations-only", is_flag=True,
              help="Only the Navcam locations: no line, and in CSV no other rows.")
@click.option("--reference", is_flag=True,
              help="Write the imported reference path (e.g. the Analyst's Notebook CORRECTED "
              "positions) instead of the corrected one.")
@click.option("--with-reference", is_flag=True,
              help="Add the reference path as a layer of its own (GeoPackage layer "
              "'reference', KML folder, GeoJSON feature kind=reference).")
@click.option("--with-places", is_flag=True,
              help="Add the project's places as a layer of their own ('places').")
@click.option("--z-from-dem", is_flag=True,
              help="Fill heights the imported file did not give from the DEM layer under "
              "each point.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Output file ('-' for stdout). Default: <site>-traverse-<which>.<ext> here.")
@overwrite_option
@click.pass_context
@handle_errors
def export_cmd(ctx: click.Context, fmt: str | None, original: bool, locations_only: bool,
               reference: bool, with_reference: bool, with_places: bool, z_from_dem: bool,
               output: Path | None, overwrite: bool) -> None:
    """Export the traverse and its Navcam locations in Mars lon/lat (IAU_2015:49900).

    KML opens in Google Earth's Mars mode; GeoPackage has layers 'traverse' and 'locations'
    (and 'reference', 'places'); GeoJSON names the Mars CRS in a top-level "crs" member; CSV
    has one row per point.  Sol, site, drive, Z and the imported file's own attributes are
    kept; unknown values are empty.  An output file that exists needs --overwrite; the file
    is written under a temporary name and renamed when complete.
    """
    options: dict[str, Any] = {"reference": reference, "with_reference": with_reference,
                               "with_places": with_places, "z_from_dem": z_from_dem}
    if fmt is None:
        if output is None or str(output) == "-":
            raise InputError("give --format (kml, geojson, gpkg or csv) or an -o file name "
                             "with one of their extensions")
        fmt = format_from_path(output)
    fmt = fmt.lower()
    project = open_project(ctx, create=False)
    if output is not None and str(output) == "-":
        body, _, _ = export_bytes(project, fmt, original=original,
                                  locations_only=locations_only, **options)
        sys.stdout.buffer.write(body)
        sys.stdout.buffer.flush()
        return
    if output is not None:
        check_output(output, overwrite)  # before the work, and again once the name is known
    data = collect(project, original=original, locations_only=locations_only, **options)
    if output is None:
        output = Path(default_filename(data, fmt))
        check_output(output, overwrite)
    out = write_export(data, output, fmt)
    if not is_quiet(ctx):
        click.echo(f"wrote {out} ({fmt}, {data.which} traverse, {len(data.locations)} "
                   "locations)", err=True)
