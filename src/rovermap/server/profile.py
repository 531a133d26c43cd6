"""Heights as data over HTTP: elevation tiles of DEM layers and elevation profiles.

- ``GET /api/layers/{layer}/elevation/{z}/{x}/{y}.png``: a Terrarium PNG elevation tile of a
  DEM layer on its pyramid grid, every level (:mod:`rovermap.elevation`); ETag from the DEM
  file, revalidated (``no-cache``).
- ``GET /api/layers/{layer}/elevation/tilejson.json``: TileJSON 3.0.0 of those tiles with
  ``"encoding": "terrarium"``.
- ``GET /api/profile?line=x0,y0,x1,y1[,...]&n=256[&layer=ID]``: the profile along a
  polyline of site points (:mod:`rovermap.profile`): ground distances on the sphere, the
  height of a DEM layer (``layer``, default the top-most DEM layer with a kept DEM) and of the
  Navcam DEMs at their corrected positions, each with its slope.
"""

from __future__ import annotations

import asyncio
import math
import os
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route

from .. import elevation as elev
from .. import profile as prof
from ..errors import InputError, NotFoundError
from .tilejson import Grid, base_url, find_grid, tilejson

if TYPE_CHECKING:
    from ..project import Project

DEFAULT_SAMPLES = 256


def _dem_layers(project: Project) -> list[dict[str, Any]]:
    """DEM layers with a kept float DEM, top first."""
    out = []
    for lay in sorted(project.layers(), key=lambda lay: -int(lay["position"])):
        dem = (lay.get("info") or {}).get("dem") if lay["kind"] == "dem" else None
        if dem and dem.get("file") and (Path(project.root) / dem["file"]).is_file():
            out.append(lay)
    return out


def _dem_layer(project: Project, layer_id: str) -> tuple[dict[str, Any], Path]:
    for lay in _dem_layers(project):
        if lay["id"] == layer_id:
            return lay, Path(project.root) / lay["info"]["dem"]["file"]
    raise NotFoundError(f"no DEM layer {layer_id!r} with heights (a layer added with "
                        "`rovermap basemap add --dem`)")


def _int(raw: str, name: str) -> int:
    if not raw.isdigit() or len(raw) > 9:
        raise NotFoundError(f"bad tile {name} {raw!r}")
    return int(raw)


def elevation_tile(request: Request) -> Response:
    project = request.app.state.site.project
    frame = project.require_site()
    lay, path = _dem_layer(project, request.path_params["layer"])
    info = lay["info"]
    z, x = _int(request.path_params["z"], "z"), _int(request.path_params["x"], "x")
    y = _int(request.path_params["y"], "y")
    max_zoom, ts = int(info["max_zoom"]), int(info["tile_size"])
    cols, rows = elev.tile_count(int(info["width"]), int(info["height"]), max_zoom, ts,
                                 min(z, max_zoom))
    if z > max_zoom or x >= cols or y >= rows:
        raise NotFoundError(f"no elevation tile {z}/{x}/{y} of layer {lay['id']!r}")
    st = os.stat(path)
    etag = f'"e{st.st_size:x}-{st.st_mtime_ns:x}-{z}-{x}-{y}"'
    headers = {"ETag": etag, "Cache-Control": "no-cache"}
    if request.headers.get("if-none-match") == etag:
        return Response(status_code=304, headers=headers)
    e = info["extent"]
    bounds = elev.tile_bounds((float(e[0]), float(e[1]), float(e[2]), float(e[3])),
                              float(info["resolution"]), max_zoom, ts, z, x, y)
    heights = elev.read_heights(path, frame, bounds, (ts, ts))
    return Response(elev.encode_png(heights), media_type="image/png", headers=headers)


TERRARIUM = ("heights in metres, Terrarium RGB: h = R*256 + G + B/256 - 32768; "
             "alpha 0 = no data")


def elevation_url(layer_id: str) -> str:
    """The elevation tile URL template of DEM layer ``layer_id`` (``{z}/{x}/{y}`` kept)."""
    return f"/api/layers/{layer_id}/elevation/{{z}}/{{x}}/{{y}}.png"


def elevation_grids(request: Request, layers: list[Grid]) -> list[Grid]:
    """The elevation tiles of every DEM layer with kept heights, as layers of their own
    (id ``<layer>-heights``; the DEM's own pyramid grid, Terrarium PNG), top first.
    ``layers``: the project's :func:`~.tilejson.grids`, already computed by the caller."""
    out = []
    by_id = {g.layer_id: g for g in layers}
    for lay in _dem_layers(request.app.state.site.project):
        g = by_id.get(str(lay["id"]))
        if g is not None:
            out.append(replace(g, layer_id=f"{g.layer_id}-heights", name=f"{g.name} (heights)",
                               kind="elevation", url=elevation_url(g.layer_id),
                               media="image/png"))
    return out


def elevation_tilejson(request: Request) -> JSONResponse:
    project = request.app.state.site.project
    lay, _ = _dem_layer(project, request.path_params["layer"])
    grid = find_grid(request, lay["id"])
    doc = tilejson(grid, project.site, base_url(request))
    doc["name"] = f"{grid.name} (heights)"
    doc["tiles"] = [base_url(request) + elevation_url(str(lay["id"]))]
    doc["encoding"] = "terrarium"
    doc["description"] = TERRARIUM
    if "rovermap" in doc:
        doc["rovermap"]["format"] = "image/png"
    return JSONResponse(doc, headers={"Cache-Control": "no-cache"})


def _parse_line(raw: str | None) -> np.ndarray:
    if not raw:
        raise InputError("give line=x0,y0,x1,y1[,...] (site metres)")
    try:
        v = [float(t) for t in raw.split(",")]
    except ValueError as exc:
        raise InputError(f"line must be comma-separated numbers, got {raw!r}") from exc
    if len(v) < 4 or len(v) % 2 or not all(math.isfinite(t) for t in v):
        raise InputError("line needs an even count (>= 4) of finite numbers: x0,y0,x1,y1,...")
    return np.asarray(v, dtype=np.float64).reshape(-1, 2)


def profile_json(project: Project, positions: np.ndarray, line: np.ndarray, n: int,
                 layer_id: str | None) -> dict[str, Any]:
    """The ``/api/profile`` document (see docs/api.md)."""
    frame = project.site
    if frame is None:
        raise NotFoundError("the project has no site frame yet (add a basemap)")
    pts = prof.sample_polyline(line, n)
    dist = prof.ground_distances(frame, pts)
    out: dict[str, Any] = {
        "line": line.tolist(), "n": n, "length_m": round(float(dist[-1]), 4),
        "x": prof.nan_to_none(pts[:, 0]), "y": prof.nan_to_none(pts[:, 1]),
        "distance_m": prof.nan_to_none(dist), "dem": None, "navcam": None,
    }
    layers = _dem_layers(project)
    if layer_id is not None:
        layers = [_dem_layer(project, layer_id)[0]]
    for lay in layers:
        z = prof.dem_heights(Path(project.root) / lay["info"]["dem"]["file"], frame, pts)
        if np.isfinite(z).any() or layer_id is not None:
            out["dem"] = {"layer": lay["id"], "name": lay["name"],
                          "elevation": prof.nan_to_none(z),
                          "slope_deg": prof.nan_to_none(prof.slope_deg(dist, z), 2),
                          **prof.summary(z)}
            break
    h, e, point = prof.navcam_heights(project, positions, pts)
    if np.isfinite(h).any():
        # slopes within one location's DEM only (heights of two DEMs share no datum)
        out["navcam"] = {"height": prof.nan_to_none(h),
                         "elevation": prof.nan_to_none(e),
                         "point": [int(k) if k >= 0 else None for k in point],
                         "slope_deg": prof.nan_to_none(_slope_by_point(dist, h, point), 2),
                         "locations": sorted({int(k) for k in point if k >= 0})}
    return out


def _slope_by_point(dist: np.ndarray, h: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Slope along the line, computed within each run of samples on one location's DEM."""
    out = np.full(len(h), np.nan)
    start = 0
    for i in range(1, len(h) + 1):
        if i == len(h) or point[i] != point[start]:
            if point[start] >= 0 and i - start >= 2:
                out[start:i] = prof.slope_deg(dist[start:i], h[start:i])
            start = i
    return out


async def profile(request: Request) -> JSONResponse:
    q = request.query_params
    line = _parse_line(q.get("line"))
    raw_n = q.get("n", str(DEFAULT_SAMPLES))
    if not raw_n.isdigit():
        raise InputError(f"n must be a whole number of samples, got {raw_n!r}")
    site = request.app.state.site
    pos, *_ = site.path()
    doc = await asyncio.to_thread(profile_json, site.project, pos, line, int(raw_n),
                                  q.get("layer") or None)
    return JSONResponse(doc)


routes = [
    Route("/api/profile", profile),
    Route("/api/layers/{layer}/elevation/tilejson.json", elevation_tilejson),
    Route("/api/layers/{layer}/elevation/{z}/{x}/{y}.png", elevation_tile),
]
