"""The ASGI application: the JSON API of docs/api.md, the tile fast path and the front end.

The server is a thin wrapper over the library (:mod:`rovermap.project`,
:mod:`rovermap.corrections`, ...); the library never imports Starlette.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import threading
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import numpy as np
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response, StreamingResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from .. import corrections
from ..errors import InputError, NotFoundError, RovermapError
from ..navcam.query import query_height
from ..project import Project
from .errors import PayloadTooLargeError, rovermap_error
from .settings import Settings
from .tiles import TileMiddleware, TileStore


class SiteState:
    """Per-process view of the project: cached corrected path, change notification."""

    def __init__(self, project: Project) -> None:
        self.project = project
        self._lock = threading.Lock()
        self._cache_key: tuple[int, int] | None = None
        self._cache: tuple[np.ndarray, dict[int, tuple[float, float]], Any] | None = None
        self.listeners: set[asyncio.Queue[str]] = set()

    def versions(self) -> dict[str, int]:
        p = self.project
        return {
            "version": corrections.version(p),
            "traverse_version": int(p.get_meta("traverse_version", 0)),
            "mosaics_version": int(p.get_meta("mosaics_version", 0)),
        }

    def path(self) -> tuple[np.ndarray, dict[int, tuple[float, float]], Any, int]:
        """(corrected positions, anchors, traverse, version), recomputed only on change."""
        v = self.versions()
        key = (v["version"], v["traverse_version"])
        with self._lock:
            if self._cache_key != key or self._cache is None:
                trav = self.project.traverse()
                anchors = corrections.state(self.project).anchors
                if trav is None:
                    pos = np.zeros((0, 2))
                else:
                    pos = corrections.corrected_positions(trav.xy, anchors)
                self._cache = (pos, anchors, trav)
                self._cache_key = key
            pos, anchors, trav = self._cache
        return pos, anchors, trav, key[0]


def _state(request: Request) -> SiteState:
    return request.app.state.site  # type: ignore[no-any-return]


def _user(request: Request, body: dict[str, Any] | None = None) -> str:
    if body and isinstance(body.get("user"), str):
        return body["user"]
    return request.headers.get("x-rovermap-user", "anonymous")


async def _json_body(request: Request) -> dict[str, Any]:
    limit = request.app.state.settings.max_body
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise PayloadTooLargeError(f"request body of {declared} bytes exceeds {limit}")
    chunks = []
    size = 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise PayloadTooLargeError(f"request body exceeds {limit} bytes")
        chunks.append(chunk)
    try:
        body = json.loads(b"".join(chunks) or b"null")
    except (ValueError, UnicodeDecodeError) as exc:
        raise InputError(f"malformed JSON body: {exc}") from exc
    if not isinstance(body, dict):
        raise InputError("the request body must be a JSON object")
    return body


def _int(value: Any, name: str, *, required: bool = True) -> int | None:
    if value is None and not required:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise InputError(f"{name} must be an integer, got {value!r}")
    try:
        f = float(value)
    except ValueError as exc:
        raise InputError(f"{name} must be an integer, got {value!r}") from exc
    if not math.isfinite(f) or f != int(f):
        raise InputError(f"{name} must be an integer, got {value!r}")
    return int(f)


def _float_arg(request: Request, name: str) -> float:
    raw = request.query_params.get(name)
    try:
        v = float(raw) if raw is not None else math.nan
    except ValueError as exc:
        raise InputError(f"query parameter {name} must be a number, got {raw!r}") from exc
    if not math.isfinite(v):
        raise InputError(f"query parameter {name} must be a finite number, got {raw!r}")
    return v


# -- site and layers --------------------------------------------------------------------------
def _tile_url(layer: dict[str, Any]) -> str:
    info = layer["info"]
    path = info.get("path") or f"{{z}}/{{x}}/{{y}}.{info.get('ext', 'webp')}"
    return f"/tiles/{layer['id']}/{path}"


def site(request: Request) -> JSONResponse:
    st = _state(request)
    p = st.project
    frame = p.site
    layers = p.layers()
    ext = [lay["info"]["extent"] for lay in layers
           if lay["kind"] != "mosaic" and "extent" in lay["info"]]
    if ext:
        a = np.array(ext, dtype=float)
        extent = [a[:, 0].min(), a[:, 1].min(), a[:, 2].max(), a[:, 3].max()]
    else:
        pos, *_ = st.path()
        extent = ([*pos.min(axis=0) - 50, *pos.max(axis=0) + 50] if len(pos)
                  else [-500.0, -500.0, 500.0, 500.0])
    return JSONResponse({
        "name": p.get_meta("site_name", p.root.name),
        "frame": frame.to_dict() if frame else None,
        "extent": [float(v) for v in extent],
        **st.versions(),
    })


def layers(request: Request) -> JSONResponse:
    out = [lay | {"tile_url": _tile_url(lay)}
           for lay in _state(request).project.layers() if lay["kind"] != "mosaic"]
    return JSONResponse(out)


async def patch_layer(request: Request) -> JSONResponse:
    body = await _json_body(request)
    fields: dict[str, Any] = {}
    if "visible" in body:
        if not isinstance(body["visible"], bool):
            raise InputError("visible must be true or false")
        fields["visible"] = int(body["visible"])
    if "opacity" in body:
        o = body["opacity"]
        if isinstance(o, bool) or not isinstance(o, int | float) or not 0 <= o <= 1:
            raise InputError("opacity must be a number from 0 to 1")
        fields["opacity"] = float(o)
    if "position" in body:
        fields["position"] = _int(body["position"], "position")
    if not fields:
        raise InputError("nothing to change: give visible, opacity or position")
    lay = _state(request).project.update_layer(request.path_params["layer"], **fields)
    return JSONResponse(lay | {"tile_url": _tile_url(lay)})


def query(request: Request) -> JSONResponse:
    x, y = _float_arg(request, "x"), _float_arg(request, "y")
    st = _state(request)
    p = st.project
    out: dict[str, Any] = {"x": x, "y": y, "lon": None, "lat": None,
                           "pixels": [], "elevation": None, "navcam": None}
    if p.site is not None:
        lon, lat = p.site.to_lonlat(x, y)
        out["lon"], out["lat"] = float(lon), float(lat)
    from ..raster import query_layers

    out.update(query_layers(p, x, y))
    pos, _, trav, _ = st.path()
    out["navcam"] = query_height(p, pos, x, y, None if trav is None else trav.z)
    return JSONResponse(out)


def places(request: Request) -> JSONResponse:
    p = _state(request).project
    frame = p.site
    out = []
    for pl in p.places():
        lon, lat = frame.to_lonlat(pl.x, pl.y) if frame else (None, None)
        out.append({"name": pl.name, "kind": pl.kind, "x": pl.x, "y": pl.y,
                    "lon": None if lon is None else float(lon),
                    "lat": None if lat is None else float(lat), "props": pl.props})
    return JSONResponse(out)


# -- traverse and corrections -----------------------------------------------------------------
def traverse(request: Request) -> JSONResponse:
    pos, anchors, trav, version = _state(request).path()
    if trav is None:
        return JSONResponse({"version": version, "n": 0, "reported": [], "corrected": [],
                             "sol": [], "site": [], "drive": [], "pairs": [], "anchors": {}})
    return JSONResponse({
        "version": version,
        "n": len(trav),
        "reported": trav.xy.ravel().tolist(),
        "corrected": pos.ravel().tolist(),
        "sol": trav.sol.tolist(), "site": trav.site.tolist(), "drive": trav.drive.tolist(),
        "pairs": trav.pairs.tolist(),
        "anchors": {str(k): list(v) for k, v in sorted(anchors.items())},
    })


def location(request: Request) -> JSONResponse:
    idx = _int(request.path_params["idx"], "location")
    st = _state(request)
    pos, anchors, trav, version = st.path()
    if trav is None or idx is None or not 0 <= idx < len(trav):
        raise NotFoundError(f"no traverse location {request.path_params['idx']}")
    p = st.project
    lonlat = None
    if p.site is not None:
        lon, lat = p.site.to_lonlat(pos[idx, 0], pos[idx, 1])
        lonlat = [float(lon), float(lat)]
    site_no, drive = int(trav.site[idx]), int(trav.drive[idx])
    mosaic = next((m for m in p.mosaics() if m["point"] == idx), None)
    return JSONResponse({
        "idx": idx, "version": version, "sol": int(trav.sol[idx]), "site": site_no,
        "drive": drive, "pairs": int(trav.pairs[idx]),
        "reported": trav.xy[idx].tolist(), "corrected": pos[idx].tolist(), "lonlat": lonlat,
        "anchored": idx in anchors,
        "history": corrections.history(p, idx),
        "meta": p.location_meta(site_no, drive),
        "props": (trav.props[idx] if trav.props else {}),
        "mosaic": None if mosaic is None else {"draw_order": mosaic["draw_order"]},
    })


def _event_json(ev: Any) -> dict[str, Any]:
    return {"id": ev.id, "ts": ev.ts, "user": ev.user, "kind": ev.kind, "point": ev.point,
            "from": list(ev.from_xy) if ev.from_xy else None,
            "to": list(ev.to_xy) if ev.to_xy else None, "target": ev.target}


async def _edit(request: Request, kind: str) -> JSONResponse:
    body = await _json_body(request)
    base = _int(body.get("base_version"), "base_version")
    kwargs: dict[str, Any] = {}
    if kind in ("move", "reset"):
        kwargs["point"] = _int(body.get("point"), "point")
    if kind == "move":
        x, y = body.get("x"), body.get("y")
        if isinstance(x, bool) or isinstance(y, bool) or not isinstance(x, int | float) \
                or not isinstance(y, int | float):
            raise InputError("x and y must be numbers")
        kwargs["to"] = (x, y)
    if kind == "restore":
        kwargs["target"] = _int(body.get("version"), "version")
    p = _state(request).project
    ev = await asyncio.to_thread(
        corrections.append, p, kind, user=_user(request, body), base_version=base, **kwargs)
    _notify(request.app)
    return JSONResponse({"version": ev.id, "event": _event_json(ev)})


async def move(request: Request) -> JSONResponse:
    return await _edit(request, "move")


async def reset(request: Request) -> JSONResponse:
    return await _edit(request, "reset")


async def undo(request: Request) -> JSONResponse:
    return await _edit(request, "undo")


async def redo(request: Request) -> JSONResponse:
    return await _edit(request, "redo")


async def restore(request: Request) -> JSONResponse:
    return await _edit(request, "restore")


def history(request: Request) -> JSONResponse:
    return JSONResponse(corrections.history(_state(request).project))


# -- change stream (Server-Sent Events) -------------------------------------------------------
def _notify(app: Starlette) -> None:
    app.state.wake.set()


async def _poller(app: Starlette) -> None:
    """Watch the database (other workers, the CLI) and tell every listener about changes."""
    st: SiteState = app.state.site
    last = await asyncio.to_thread(st.versions)
    while True:
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(app.state.wake.wait(), timeout=0.25)
        app.state.wake.clear()
        try:
            now = await asyncio.to_thread(st.versions)
        except Exception:
            continue
        if now != last:
            last = now
            msg = f"event: version\ndata: {json.dumps(now)}\n\n"
            for q in list(st.listeners):
                q.put_nowait(msg)


async def stream(request: Request) -> StreamingResponse:
    st = _state(request)
    q: asyncio.Queue[str] = asyncio.Queue()
    st.listeners.add(q)
    first = await asyncio.to_thread(st.versions)

    async def events() -> AsyncIterator[str]:
        try:
            yield f"retry: 1000\nevent: version\ndata: {json.dumps(first)}\n\n"
            while True:
                try:
                    msg = await asyncio.wait_for(q.get(), timeout=15)
                except TimeoutError:
                    msg = ": keep-alive\n\n"
                yield msg
        finally:
            st.listeners.discard(q)

    return StreamingResponse(events(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})


# -- export, mosaics, overlay -----------------------------------------------------------------
def export(request: Request) -> Response:
    fmt = request.query_params.get("format", "geojson")
    if fmt not in ("kml", "geojson", "gpkg", "csv"):
        raise InputError(f"unknown export format {fmt!r} (kml, geojson, gpkg or csv)")
    original = request.query_params.get("original", "0") in ("1", "true", "yes")
    st = _state(request)
    pos, anchors, _, _ = st.path()
    from ..export import export_bytes

    data, media, filename = export_bytes(st.project, fmt, positions=None if original else pos,
                                         original=original, anchors=anchors)
    return Response(data, media_type=media,
                    headers={"Content-Disposition": f'attachment; filename="{filename}"'})


def mosaics(request: Request) -> JSONResponse:
    p = _state(request).project
    out = [{"point": m["point"], "draw_order": m["draw_order"], "layer_id": m["layer_id"],
            "info": m["info"], "tile_url": _tile_url({"id": m["layer_id"], "info": m["info"]})}
           for m in p.mosaics()]
    return JSONResponse(out)


async def mosaic_order(request: Request) -> JSONResponse:
    body = await _json_body(request)
    point = _int(request.path_params["point"], "point")
    p = _state(request).project
    await asyncio.to_thread(p.set_mosaic_order, point, str(body.get("where")))
    _notify(request.app)
    return JSONResponse({"ok": True, **_state(request).versions()})


def overlay(request: Request) -> JSONResponse:
    z = _int(request.query_params.get("z"), "z")
    x = _int(request.query_params.get("x"), "x")
    y = _int(request.query_params.get("y"), "y")
    w = request.query_params.get("without")
    without = None if w in (None, "") else _int(w, "without")
    st = _state(request)
    pos, _, _, _ = st.path()
    from ..overlay import overlay_plan

    return JSONResponse(overlay_plan(st.project, z, x, y, pos, without=without))


# -- front end --------------------------------------------------------------------------------
def _index(web: Path) -> Any:
    def index(request: Request) -> Response:
        f = web / "index.html"
        if not f.exists():
            return JSONResponse({"error": f"front end not found at {f}"}, status_code=404)
        return FileResponse(f, headers={"Cache-Control": "no-cache"})

    return index


class CachedStatic(StaticFiles):
    """Static files with a Cache-Control header (0: always revalidate, by ETag)."""

    def __init__(self, *, directory: Path, max_age: int) -> None:
        super().__init__(directory=directory)
        self.cache_control = "no-cache" if max_age <= 0 else f"public, max-age={max_age}"

    def file_response(self, *args: Any, **kwargs: Any) -> Response:
        resp = super().file_response(*args, **kwargs)
        resp.headers["Cache-Control"] = self.cache_control
        return resp


def create_app(settings: Settings) -> Any:
    """The ASGI app for the project folder ``settings.data``."""
    project = Project(settings.data, create=True)
    web = settings.web_dir
    routes = [
        Route("/", _index(web)),
        Route("/api/site", site),
        Route("/api/layers", layers),
        Route("/api/layers/{layer}", patch_layer, methods=["PATCH"]),
        Route("/api/query", query),
        Route("/api/places", places),
        Route("/api/traverse", traverse),
        Route("/api/locations/{idx}", location),
        Route("/api/corrections", move, methods=["POST"]),
        Route("/api/corrections/reset", reset, methods=["POST"]),
        Route("/api/undo", undo, methods=["POST"]),
        Route("/api/redo", redo, methods=["POST"]),
        Route("/api/restore", restore, methods=["POST"]),
        Route("/api/history", history),
        Route("/api/stream", stream),
        Route("/api/export", export),
        Route("/api/mosaics", mosaics),
        Route("/api/mosaics/{point}/order", mosaic_order, methods=["POST"]),
        Route("/api/overlay", overlay),
    ]
    if (web / "src").is_dir():
        routes.append(Mount("/src", CachedStatic(directory=web / "src", max_age=0)))
    if (web / "node_modules").is_dir():
        routes.append(Mount("/vendor", CachedStatic(directory=web / "node_modules",
                                                    max_age=86400)))

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        task = asyncio.create_task(_poller(app))
        try:
            yield
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    app = Starlette(routes=routes, lifespan=lifespan,
                    exception_handlers={RovermapError: rovermap_error})
    app.state.settings = settings
    app.state.site = SiteState(project)
    app.state.wake = asyncio.Event()
    store = TileStore(project.tiles_dir, settings.tile_cache_mb << 20)
    app.state.tiles = store
    return TileMiddleware(app, store)
