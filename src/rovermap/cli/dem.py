"""`rovermap dem export LOCATION`: a location's Navcam DEM as a Cloud-Optimized GeoTIFF."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np
import rasterio

from ..cog import scratch_tif, write_cog
from ..errors import InputError, NotFoundError
from ..navcam.batch import parse_location, point_of
from ..navcam.products import (
    DEM_NODATA,
    SIZE_M,
    location_position,
    product_dir,
    write_dem_tif,
    write_hillshade_tif,
)
from ..project import Project
from .options import check_output, handle_errors, main, open_project, overwrite_option, say


@main.group()
def dem() -> None:
    """Navcam DEMs (paper section III.A)."""


@dem.command("export")
@click.argument("location")
@click.option("--format", "fmt", type=click.Choice(["tif"]), default="tif", show_default=True,
              help="Output format: a float32 Cloud-Optimized GeoTIFF with nodata.")
@click.option("--hillshade", is_flag=True,
              help="Also write a hillshade GeoTIFF, <output>-hillshade.tif.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Output file (default: ./dem-<point>.tif).")
@overwrite_option
@click.pass_context
@handle_errors
def export(ctx: click.Context, location: str, fmt: str, hillshade: bool,
           output: Path | None, overwrite: bool) -> None:
    """Write LOCATION's DEM (a point index or SITE:DRIVE), georeferenced where it is now.

    The georeference is the location's corrected position when it has one, else the reported
    one, in the site's projected CRS; a correction with a heading turns the DEM about the
    location, and the file is re-gridded north-up (bilinear) to follow it; heights are
    metres, z up, relative to the rover.
    The file is a Cloud-Optimized GeoTIFF (tiled, deflate, overviews); an existing output
    needs --overwrite.
    """
    project = open_project(ctx, create=False)
    site = project.require_site()
    trav = project.traverse()
    if trav is None:
        raise NotFoundError(f"{project.root}: the project has no traverse")
    loc = parse_location(location)
    point = point_of(trav, loc)
    src = _dem_file(project, point)
    with rasterio.open(src) as ds:
        z = ds.read(1).astype(np.float32)
        nod = ds.nodata
    if nod is not None:
        z[z == np.float32(nod)] = np.nan
    if z.shape[0] != z.shape[1]:
        raise InputError(f"{src}: not a square Navcam DEM ({z.shape})")
    cell = SIZE_M / z.shape[0]
    x0, y0 = location_position(project, point)
    # a correction with a heading turns the DEM about the location: re-grid it north-up
    # (rovermap.localize.grid.rotate_dem), so the file needs no rotated geotransform
    from ..localize.grid import rotate_dem
    from ..localize.run import mosaic_rotations

    rot = mosaic_rotations(project).get(point)
    if rot:
        z = rotate_dem(z, rot)
    out = output or Path(f"dem-{point}.tif")
    hs = out.with_name(out.stem + "-hillshade.tif")
    check_output(out, overwrite)
    if hillshade:
        check_output(hs, overwrite)
    with scratch_tif() as tmp:
        write_dem_tif(tmp, z, site, x0, y0, cell_m=cell)
        write_cog(tmp, out)
    say(f"wrote {out} (COG, {z.shape[1]} x {z.shape[0]} float32, nodata {DEM_NODATA:g}, "
        f"centred on site ({x0:.2f}, {y0:.2f}) m"
        + (f", re-gridded {rot:+.2f}° for the corrected heading)" if rot else ")"))
    if hillshade:
        with scratch_tif() as tmp:
            write_hillshade_tif(tmp, z, site, x0, y0, cell_m=cell)
            write_cog(tmp, hs)
        say(f"wrote {hs}")


def _dem_file(project: Project, point: int) -> Path:
    root = Path(project.root)
    for m in project.mosaics():
        if int(m["point"]) == point and (root / m["dem_path"]).is_file():
            return root / str(m["dem_path"])
    f = product_dir(root, point) / "dem.tif"
    if f.is_file():
        return f
    raise NotFoundError(f"location {point} has no Navcam DEM (run `rovermap navcam add` first)")

