"""The project's basemap layers: naming, building into ``tiles/<id>/`` and registering.

:func:`add_image_layer` plans the site frame (the first basemap defines it), picks a unique
layer id, builds the pyramid atomically and registers it; :func:`remove_layer` undoes that.
"""

from __future__ import annotations

import contextlib
import re
import unicodedata
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..build import pause_at, remove_aside, settle
from ..errors import InputError, NotFoundError
from ..layers import new_build_id, pyramid_dir
from ..types import DemStyle, LayerKind, TileFormat
from .builder import build_pyramid
from .plan import PyramidOptions, default_site

if TYPE_CHECKING:
    from ..project import Project

__all__ = ["add_image_layer", "remove_layer", "slugify"]


def slugify(name: str) -> str:
    """A layer id from a name: lower-case ASCII letters, digits and single dashes.

    Examples
    --------
    >>> slugify("HiRISE ESP_012345_1755 (red)"), slugify("   "), slugify("Gale DEM.tif")
    ('hirise-esp_012345_1755-red', 'layer', 'gale-dem-tif')
    """
    s = unicodedata.normalize("NFKD", name).encode("ascii", "ignore").decode().lower()
    s = re.sub(r"[^a-z0-9_]+", "-", s).strip("-")
    return s[:60] or "layer"


def _default_name(path: Path) -> str:
    return path.stem if path.suffix else path.name


def _unique_id(project: Project, name: str) -> str:
    base = slugify(name)
    taken = {lay["id"] for lay in project.layers()}
    lid, n = base, 1
    while lid in taken or (project.tiles_dir / lid).exists():
        n += 1
        lid = f"{base}-{n}"
    return lid


def _replaced(project: Project, name: str) -> dict[str, Any] | None:
    """The basemap layer ``--replace`` means: id ``slugify(name)`` or named ``name``."""
    layers = [lay for lay in project.layers() if lay["kind"] in ("image", "dem")]
    for lay in layers:
        if lay["id"] == slugify(name) or lay["id"] == name:
            return lay
    named = [lay for lay in layers if lay["name"] == name]
    return named[0] if len(named) == 1 else None


def add_image_layer(
    project: Project,
    path: Path,
    *,
    name: str | None = None,
    kind: LayerKind = "image",
    fmt: TileFormat = "webp",
    tile_size: int = 256,
    pixel_size: float | None = None,
    origin: tuple[float, float] | None = None,
    dem_style: DemStyle = "hillshade",
    progress: bool = True,
    quality: int | None = None,
    disk_free: Callable[[Path], int] | None = None,
    replace: bool = False,
) -> dict[str, Any]:
    """Build a basemap (or DEM) layer's pyramid in the project and register it.

    The first basemap of a project defines the site frame (:func:`default_site`); later ones
    are placed (and if need be reprojected) in it.  The layer id is a unique slug of ``name``
    (default: the file name without extension); with ``replace`` the layer of that id (or
    that name) is rebuilt in place instead: same id, position, visibility and opacity, a new
    build (so new tile URLs, :mod:`rovermap.layers`).

    The pyramid is one build, ``DATA/tiles/<id>/<build>/``, published atomically with a
    pending marker and registered (:mod:`rovermap.build`); a DEM's float heights are kept in
    it as ``dem.tif`` (``info.dem.file``, relative to the project folder).  Returns the
    registered layer (``project.layer(id)``: ``{id, name, kind, position, visible, opacity,
    source, info: <pyramid.json>}``).
    """
    path = Path(path).absolute()
    name = name or _default_name(path)
    old = _replaced(project, name) if replace else None
    if old is not None and old["kind"] != kind:
        raise InputError(f"layer {old['id']!r} is a {old['kind']} layer; cannot replace it "
                            f"with {'a DEM' if kind == 'dem' else 'an image'} ({path})")
    if old is not None:
        name = old["name"] if name == _default_name(path) else name
    site = project.site
    new_site = site is None
    if site is None:
        site = default_site(path, pixel_size=pixel_size, origin=origin)
    lid = old["id"] if old is not None else (slugify(name) if replace else
                                             _unique_id(project, name))
    build = new_build_id()
    dest = pyramid_dir(project.tiles_dir, lid, build)
    dem_copy = dest / "dem.tif" if kind == "dem" else None
    pending = {"type": "layer", "id": lid, "name": name, "kind": kind, "source": str(path),
               "site": site.to_dict() if new_site else None}
    opts = PyramidOptions(
        tile_size=tile_size, fmt=fmt, quality=quality, site=site, pixel_size=pixel_size,
        origin=origin, progress=progress, kind=kind, dem_style=dem_style, dem_copy=dem_copy,
        dem_ref=dem_copy.relative_to(project.root).as_posix() if dem_copy is not None else None,
        disk_free=disk_free, build=build, pending=pending)
    try:
        info = build_pyramid(path, dest, opts)
        pause_at("renamed")
        if new_site:
            project.set_site(site)
        keep: dict[str, Any] = {} if old is None else {
            "opacity": float(old["opacity"]), "visible": bool(old["visible"])}
        project.add_layer(lid, name, kind, info=info, source=str(path), **keep)
    except BaseException:
        remove_aside(dest)
        if old is None:
            with contextlib.suppress(OSError):
                (project.tiles_dir / lid).rmdir()  # only when empty
        raise
    pause_at("registered")
    settle(project.tiles_dir / lid, build)
    return project.layer(lid)


def remove_layer(project: Project, layer_id: str) -> dict[str, Any]:
    """Unregister an image/DEM layer and delete its pyramids (and kept DEM); return the layer.

    Unregistered first, then the folder is renamed to a temporary name and deleted: a kill
    in between leaves tiles of a layer the project does not list, or a dead temporary, and
    :func:`rovermap.build.recover` removes either; never a listed layer without tiles.
    """
    lay = project.layer(layer_id)
    if lay["kind"] == "mosaic":
        raise NotFoundError(f"{layer_id!r} is a Navcam mosaic, not a basemap layer")
    project.remove_layer(layer_id)
    remove_aside(project.tiles_dir / layer_id)
    dem = (lay["info"].get("dem") or {}).get("file")
    if dem:
        f = (project.root / dem).resolve()
        if f.is_relative_to(project.imports_dir.resolve()):
            f.unlink(missing_ok=True)
    return lay
