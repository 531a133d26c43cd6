"""TileJSON 3.0.0 per layer: ``GET /api/layers/{layer}/tilejson.json`` (docs/api.md).

The tiles are the layer's own pyramid grid in the site's projected CRS (docs/api.md,
pyramid.json), not Web Mercator: ``bounds`` and ``center`` are planetocentric lon/lat degrees
on Mars as TileJSON asks, and the grid is stated in the extra member ``"rovermap"``
(``crs_wkt``, ``origin`` = top-left corner in projected metres, ``resolutions`` per zoom,
``tile_size``), which clients that know only Web Mercator ignore.  Standard GIS clients should
use the WMTS capabilities (:mod:`.wmts`), which carry the same grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from starlette.requests import Request
from starlette.responses import JSONResponse
from starlette.routing import Route

from ..body import SiteFrame
from ..errors import NotFoundError

TILEJSON_VERSION = "3.0.0"


@dataclass(frozen=True)
class Grid:
    """One layer's tile grid in site metres: a pyramid.json, placed.

    ``extent`` is absolute site metres (a mosaic's relative extent shifted to its location).
    """

    layer_id: str
    name: str
    kind: str
    url: str
    """Tile URL template relative to the server, with ``{z}``, ``{x}``, ``{y}``."""
    extent: tuple[float, float, float, float]
    resolution: float
    max_zoom: int
    tile_size: int
    width: int
    height: int
    media: str

    def level(self, z: int) -> tuple[float, int, int]:
        """(metres per pixel, tiles across, tiles down) of zoom level ``z``.

        Examples
        --------
        >>> g = Grid("a", "A", "image", "/t/{z}/{x}/{y}.png", (0.0, 0.0, 600.0, 300.0), 1.0, 2,
        ...          256, 600, 300, "image/png")
        >>> g.level(2), g.level(0)
        ((1.0, 3, 2), (4.0, 1, 1))
        """
        f = 2 ** (self.max_zoom - z)
        w, h = math.ceil(self.width / f), math.ceil(self.height / f)
        return self.resolution * f, math.ceil(w / self.tile_size), math.ceil(h / self.tile_size)


MEDIA = {"webp": "image/webp", "jpg": "image/jpeg", "jpeg": "image/jpeg", "png": "image/png",
         "tif": "image/tiff"}


def _tile_url(row: dict[str, Any]) -> str:
    from .app import _tile_url as url  # the server's one tile-URL builder (layers.tile_url)

    return url(row)


def grids(request: Request) -> list[Grid]:
    """Every image, DEM and mosaic layer of the project with a built pyramid, top first (as
    the browser lists them): mosaics in front-to-back draw order, then the basemaps."""
    site = request.app.state.site
    project = site.project
    out: list[Grid] = []
    pos, *_ = site.path()
    mosaics = sorted(project.mosaics(), key=lambda m: -int(m["draw_order"]))
    for m in mosaics:
        point = int(m["point"])
        if not 0 <= point < len(pos):
            continue
        g = _grid({"id": m["layer_id"], "name": f"Navcam mosaic {point}", "kind": "mosaic",
                   "info": m["info"]}, (float(pos[point, 0]), float(pos[point, 1])))
        if g is not None:
            out.append(g)
    basemaps = [lay for lay in project.layers() if lay["kind"] in ("image", "dem")]
    for lay in sorted(basemaps, key=lambda lay: -int(lay["position"])):
        g = _grid(lay, (0.0, 0.0))
        if g is not None:
            out.append(g)
    return out


def _grid(row: dict[str, Any], offset: tuple[float, float]) -> Grid | None:
    info = row.get("info") or {}
    try:
        e = [float(v) for v in info["extent"]]
        ext = str(info.get("ext", "webp"))
        return Grid(
            layer_id=str(row["id"]), name=str(row.get("name") or row["id"]),
            kind=str(row.get("kind") or info.get("kind")), url=_tile_url(row),
            extent=(e[0] + offset[0], e[1] + offset[1], e[2] + offset[0], e[3] + offset[1]),
            resolution=float(info["resolution"]), max_zoom=int(info["max_zoom"]),
            tile_size=int(info["tile_size"]), width=int(info["width"]),
            height=int(info["height"]), media=MEDIA.get(ext, "application/octet-stream"))
    except (KeyError, TypeError, ValueError, IndexError):
        return None  # not built (yet)


def find_grid(request: Request, layer_id: str) -> Grid:
    for g in grids(request):
        if g.layer_id == layer_id:
            return g
    raise NotFoundError(f"no layer {layer_id!r} with tiles (see /api/layers, /api/mosaics)")


def base_url(request: Request) -> str:
    """``http://host:port`` (plus the root path behind a proxy), no trailing slash."""
    return str(request.base_url).rstrip("/")


def tilejson(grid: Grid, frame: SiteFrame | None, base: str) -> dict[str, Any]:
    """The TileJSON 3.0.0 document of one layer."""
    x0, y0, x1, y1 = grid.extent
    out: dict[str, Any] = {
        "tilejson": TILEJSON_VERSION,
        "name": grid.name,
        "description": f"rovermap {grid.kind} layer {grid.layer_id} (site-frame tile grid; "
                       "see the 'rovermap' member and /wmts/1.0.0/WMTSCapabilities.xml)",
        "tiles": [base + grid.url],
        "scheme": "xyz",
        "minzoom": 0,
        "maxzoom": grid.max_zoom,
    }
    if frame is not None:
        lons, lats = frame.to_lonlat([x0, x1, x0, x1], [y0, y0, y1, y1])
        out["bounds"] = [float(min(lons)), float(min(lats)), float(max(lons)), float(max(lats))]
        clon, clat = frame.to_lonlat((x0 + x1) / 2, (y0 + y1) / 2)
        out["center"] = [float(clon), float(clat), grid.max_zoom]
        e0, n0 = frame.origin
        out["rovermap"] = {
            "crs_wkt": frame.crs_wkt,
            "body": frame.body.name,
            "origin": [x0 + e0, y1 + n0],
            "site_origin": [x0, y1],
            "resolutions": [grid.level(z)[0] for z in range(grid.max_zoom + 1)],
            "tile_size": grid.tile_size,
            "size": [grid.width, grid.height],
            "format": grid.media,
        }
    return out


def layer_tilejson(request: Request) -> JSONResponse:
    grid = find_grid(request, request.path_params["layer"])
    frame = request.app.state.site.project.site
    return JSONResponse(tilejson(grid, frame, base_url(request)),
                        headers={"Cache-Control": "no-cache"})


routes = [Route("/api/layers/{layer}/tilejson.json", layer_tilejson)]
