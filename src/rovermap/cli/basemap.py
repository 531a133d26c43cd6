"""`rovermap basemap add|list|remove`: orbital basemaps and DEMs as tile pyramids (paper II)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import click

from ..errors import InputError
from ..project import Project
from ..types import DemStyle, TileFormat
from .options import (
    emit_json,
    handle_errors,
    json_option,
    main,
    open_project,
    say,
    show_progress,
)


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
@click.option("--sun", "sun_text", default=None, metavar="AZ,EL",
              help="The image's sun: azimuth (degrees clockwise from north) and elevation, for "
              "localization's relief shading; default: from the image's PDS3 label (HiRISE).")
@click.option("--replace", is_flag=True,
              help="Rebuild the layer of this name (--name, default the file name) in place: "
              "same id and place in the stack, new tiles.")
@click.option("--progress/--no-progress", default=True,
              help="Show a progress bar (only ever on a terminal, never with -q).")
@click.pass_context
@handle_errors
def add(ctx: click.Context, image: Path, name: str | None, fmt: TileFormat, tile_size: int,
        quality: int | None, pixel_size: float | None, origin: tuple[float, float] | None,
        dem: bool, style: DemStyle, sun_text: str | None, replace: bool,
        progress: bool) -> None:
    """Cut IMAGE (GeoTIFF/COG, JPEG 2000, PDS3) into a tile pyramid and add it as a layer.

    The first basemap defines the site frame (its projection, reference point at its
    centre); later ones are reprojected into it when their CRS differs.  With --replace an
    existing layer is rebuilt under the same id with a new build (new tile URLs, so no
    browser or cache shows its old tiles).

    Adding a source again is an error unless --replace or a new --name: the same source is
    a layer with the id this name gives (--name, default the file name), or, without
    --name, a basemap layer built from the same file (its resolved path).
    """
    from ..localize.sun import image_sun, parse_sun, record_sun
    from ..pyramid import add_image_layer

    sun = parse_sun(sun_text) if sun_text is not None else None
    if sun is not None and dem:
        raise InputError(f"{image}: --sun is for an image, not a DEM (--dem)")
    project = open_project(ctx)
    same = _same_source(project, image, name)
    if same is not None and same["kind"] == "mosaic":
        raise InputError(f"{image}: {same['id']!r} is a Navcam mosaic's layer: give --name NEW")
    if same is not None and not replace:
        why = (f"already added as layer {same['id']!r}" if name is None and same["id"] !=
               _slug(image, name) else f"the project already has a layer {same['id']!r}")
        raise InputError(f"{image}: {why} ({same['name']}, {same['kind']}): give --replace "
                         "to rebuild it in place, or --name NEW to add another layer")
    if same is not None and name is None:
        name = same["name"]  # --replace finds the layer by its name
    lay = add_image_layer(
        project, image, name=name, kind="dem" if dem else "image", fmt=fmt,
        tile_size=tile_size, pixel_size=pixel_size, origin=origin, dem_style=style,
        progress=show_progress(ctx, progress), quality=quality, replace=replace)
    if not dem:  # the sun for localize's relief shading (rovermap.localize.sun)
        old = (same or {}).get("info", {}).get("sun")
        sun = sun or image_sun(image) or (tuple(old) if old else None)
        if sun is not None:
            lay["info"] = record_sun(project, lay["id"], sun)
            say(f"sun: azimuth {sun[0]:.1f}°, elevation {sun[1]:.1f}°", ctx)
    info = lay["info"]
    say(
        f"{'rebuilt' if same is not None else 'added'} {lay['kind']} layer {lay['id']!r} "
        f"({info['width']} x {info['height']} px, "
        f"{info['resolution']:g} m/px, zoom 0..{info['max_zoom']}, {info['format']} tiles) "
        f"-> {project.tiles_dir / lay['id'] / info['build']}", ctx)


def _slug(image: Path, name: str | None) -> str:
    from ..pyramid.registry import slugify

    return slugify(name or (image.stem if image.suffix else image.name))


def _same_source(project: Project, image: Path, name: str | None) -> dict[str, Any] | None:
    """The layer that adding ``image`` (as ``name``) would add again, if any.

    Same source: a layer with the id ``name`` gives (default: the file name), or, when no
    ``--name`` is given, a basemap layer whose ``source`` is the same resolved file.
    """
    lid = _slug(image, name)
    layers = project.layers()
    for lay in layers:
        if lay["id"] == lid:
            return lay
    if name is None:
        path = Path(image).absolute()
        for lay in layers:
            src = lay.get("source")
            if lay["kind"] in ("image", "dem") and src and _same_file(Path(src), path):
                return lay
    return None


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and a.samefile(b))
    except OSError:
        return False


def _row(lay: dict[str, Any]) -> dict[str, Any]:
    i = lay["info"]
    return {"id": lay["id"], "name": lay["name"], "kind": lay["kind"],
            "position": lay["position"], "visible": lay["visible"], "opacity": lay["opacity"],
            "width": i.get("width"), "height": i.get("height"),
            "resolution": i.get("resolution"), "max_zoom": i.get("max_zoom"),
            "format": i.get("format"), "build": i.get("build"), "source": lay.get("source")}


@basemap.command("list")
@json_option
@click.pass_context
@handle_errors
def list_(ctx: click.Context, as_json: bool) -> None:
    """List the basemap and DEM layers, top first (as the map's layer list).

    POSITION is the layer's place in the stack, the number `PATCH /api/layers/ID
    {"position": N}` sets: a higher one is drawn above a lower one.
    """
    project = open_project(ctx, create=False)
    layers = top_first(lay for lay in project.layers() if lay["kind"] in ("image", "dem"))
    if as_json:
        emit_json([_row(lay) for lay in layers])
        return
    if not layers:
        say("no basemap layers (add one with `rovermap basemap add IMAGE`)", ctx)
        return
    click.echo(f"{'id':<24} {'kind':<6} {'pos':>4} {'size (px)':>15} {'m/px':>8} {'zoom':>5}"
               "  name")
    for lay in layers:
        i = lay["info"]
        size = f"{i.get('width', '?')} x {i.get('height', '?')}"
        hidden = "" if lay["visible"] else " (hidden)"
        click.echo(f"{lay['id']:<24} {lay['kind']:<6} {lay['position']:>4} {size:>15} "
                   f"{i.get('resolution', 0):>8.3g} {i.get('max_zoom', '?'):>5}  "
                   f"{lay['name']}{hidden}")


def top_first(layers: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Layers in the order the map lists them: highest ``position`` (drawn on top) first.

    Examples
    --------
    >>> [lay["id"] for lay in top_first([{"id": "a", "position": 0},
    ...                                  {"id": "b", "position": 3}])]
    ['b', 'a']
    """
    return sorted(layers, key=lambda lay: -int(lay["position"]))


@basemap.command("set")
@click.argument("layer_id", metavar="ID")
@click.option("--position", type=click.IntRange(-(1 << 31), (1 << 31) - 1), default=None,
              help="Place in the stack: the `pos` of `basemap list`, the `position` of "
              "PATCH /api/layers/ID (higher is drawn above).")
@click.option("--opacity", type=click.FloatRange(0.0, 1.0), default=None, help="0 to 1.")
@click.option("--visible/--hidden", "visible", default=None, help="Show or hide the layer.")
@click.pass_context
@handle_errors
def set_(ctx: click.Context, layer_id: str, position: int | None, opacity: float | None,
         visible: bool | None) -> None:
    """Change basemap layer ID's place in the stack, opacity or visibility (as the map's
    layer list does; open pages follow)."""
    project = open_project(ctx, create=False)
    if project.layer(layer_id)["kind"] not in ("image", "dem"):
        raise InputError(f"{layer_id!r} is a Navcam mosaic, not a basemap layer")
    fields: dict[str, Any] = {k: v for k, v in (("position", position), ("opacity", opacity))
                              if v is not None}
    if visible is not None:
        fields["visible"] = int(visible)
    if not fields:
        raise InputError("nothing to change: give --position, --opacity, --visible or --hidden")
    lay = project.update_layer(layer_id, **fields)
    say(f"layer {lay['id']!r}: position {lay['position']}, opacity {lay['opacity']:g}, "
        f"{'visible' if lay['visible'] else 'hidden'}", ctx)


@basemap.command("remove")
@click.argument("layer_id", metavar="ID")
@click.pass_context
@handle_errors
def remove(ctx: click.Context, layer_id: str) -> None:
    """Remove basemap layer ID, its tiles and its kept DEM."""
    from ..pyramid import remove_layer

    project = open_project(ctx, create=False)
    lay = remove_layer(project, layer_id)
    say(f"removed layer {lay['id']!r} ({lay['name']})")
