"""`rovermap basemap add|list|remove`: orbital basemaps and DEMs as tile pyramids (paper II)."""

from __future__ import annotations

from pathlib import Path

import click

from .options import handle_errors, main, open_project


def _parse_origin(ctx: click.Context, param: click.Parameter, value: str | None
                  ) -> tuple[float, float] | None:
    if value is None:
        return None
    try:
        x, y = (float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected X,Y in site metres, got {value!r}") from None
    return x, y


@main.group()
def basemap() -> None:
    """Orbital basemaps (HiRISE images, DEMs) cut into tile pyramids."""


@basemap.command("add")
@click.argument("image", type=click.Path(path_type=Path, dir_okay=False))
@click.option("--name", help="Layer name (default: the file name without extension).")
@click.option("--format", "fmt", type=click.Choice(["webp", "jpeg", "png"]), default="webp",
              show_default=True, help="Tile format.")
@click.option("--tile-size", type=click.IntRange(16, 8192), default=256, show_default=True,
              help="Tile side in pixels.")
@click.option("--quality", type=click.IntRange(1, 100), default=None,
              help="WebP/JPEG quality (default 80 / 85).")
@click.option("--pixel-size", type=float, default=None,
              help="Metres per pixel, for an image without georeferencing.")
@click.option("--origin", callback=_parse_origin, default=None, metavar="X,Y",
              help="Site metres of the image's top-left corner (with --pixel-size).")
@click.option("--dem", is_flag=True, help="The image is a DEM (one band of heights).")
@click.option("--style", type=click.Choice(["hillshade", "colour"]), default="hillshade",
              show_default=True, help="How a DEM is drawn.")
@click.option("--progress/--no-progress", default=True, help="Show a progress bar.")
@click.pass_context
@handle_errors
def add(ctx: click.Context, image: Path, name: str | None, fmt: str, tile_size: int,
        quality: int | None, pixel_size: float | None, origin: tuple[float, float] | None,
        dem: bool, style: str, progress: bool) -> None:
    """Cut IMAGE (GeoTIFF/COG, JPEG 2000, PDS3) into a tile pyramid and add it as a layer.

    The first basemap defines the site frame (its projection, reference point at its
    centre); later ones are reprojected into it when their CRS differs.
    """
    from ..pyramid import add_image_layer

    project = open_project(ctx)
    lay = add_image_layer(
        project, image, name=name, kind="dem" if dem else "image", fmt=fmt,
        tile_size=tile_size, pixel_size=pixel_size, origin=origin, dem_style=style,
        progress=progress, quality=quality)
    info = lay["info"]
    click.echo(
        f"added {lay['kind']} layer {lay['id']!r} ({info['width']} x {info['height']} px, "
        f"{info['resolution']:g} m/px, zoom 0..{info['max_zoom']}, {info['format']} tiles) "
        f"-> {project.tiles_dir / lay['id']}")


@basemap.command("list")
@click.pass_context
@handle_errors
def list_(ctx: click.Context) -> None:
    """List the basemap and DEM layers, bottom first."""
    project = open_project(ctx, create=False)
    layers = [lay for lay in project.layers() if lay["kind"] in ("image", "dem")]
    if not layers:
        click.echo("no basemap layers (add one with `rovermap basemap add IMAGE`)")
        return
    click.echo(f"{'id':<24} {'kind':<6} {'size (px)':>15} {'m/px':>8} {'zoom':>5}  name")
    for lay in layers:
        i = lay["info"]
        size = f"{i.get('width', '?')} x {i.get('height', '?')}"
        click.echo(f"{lay['id']:<24} {lay['kind']:<6} {size:>15} "
                   f"{i.get('resolution', 0):>8.3g} {i.get('max_zoom', '?'):>5}  {lay['name']}")



@basemap.command("remove")
@click.argument("layer_id", metavar="ID")
@click.pass_context
@handle_errors
def remove(ctx: click.Context, layer_id: str) -> None:
    """Remove basemap layer ID, its tiles and its kept DEM."""
    from ..pyramid import remove_layer

    project = open_project(ctx, create=False)
    lay = remove_layer(project, layer_id)
    click.echo(f"removed layer {lay['id']!r} ({lay['name']})")
