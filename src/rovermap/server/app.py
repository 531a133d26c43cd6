"""The ASGI application: the JSON API of docs/api.md, the tile fast path and the front end.

The server is a thin wrapper over the library (:mod:`rovermap.project`,
:mod:`rovermap.corrections`, ...); the library never imports Starlette.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import json
import math
import threading
import time
from collections.abc import AsyncIterator
from typing import TYPE_CHECKING, Any

import msgspec
import numpy as np
from starlette.applications import Starlette
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import JSONResponse, Response, StreamingResponse
from starlette.routing import Route

from .. import corrections
from ..db import accounts
from ..errors import InputError, NotFoundError, RovermapError
from ..layers import Layer
from ..localize.run import mosaic_rotations
from ..navcam.query import query_height
from ..project import Project
from ..traverse.locations import locations as traverse_locations
from . import auth, schema
from .errors import PayloadTooLargeError, http_error, rovermap_error, server_error
from .frontend import frontend_routes, warn_if_missing
from .profile import routes as profile_routes
from .proposals import routes as proposal_routes
from .settings import Settings
from .tilejson import routes as tilejson_routes
from .tiles import TileMiddleware, TileStore
from .wmts import routes as wmts_routes

if TYPE_CHECKING:
    from ..overlay.plan import Overlay


class SiteState:
    """Per-process view of the project: cached corrected path, change notification."""

    def __init__(self, project: Project) -> None:
        self.project = project
        self._lock = threading.Lock()
        self._cache_key: tuple[int, int] | None = None
        self._cache: tuple[np.ndarray, dict[int, tuple[float, float]], Any] | None = None
        self.listeners: set[asyncio.Queue[Any]] = set()
        self._overlay: Overlay | None = None
        self._rotations: tuple[tuple[int, int], dict[str, float]] | None = None
        self._placed: tuple[tuple[int, int], Any] | None = None
        self.traverse_body: tuple[tuple[int, int, int], bytes] | None = None
        """The last ``/api/traverse`` body and the versions it shows (:func:`traverse`)."""

    def overlay(self) -> Overlay:
        """This project's mosaic overlay (masks and cached plans, :mod:`rovermap.overlay.plan`),
        made on first use and owned by this state: it goes with the app."""
        from ..overlay.plan import Overlay

        with self._lock:
            if self._overlay is None:
                self._overlay = Overlay(self.project.tiles_dir)
            return self._overlay

    def versions(self) -> dict[str, int]:
        """``version`` (of the corrections log), ``traverse_version``, ``mosaics_version``,
        ``layers_version``, ``proposals_version``: :meth:`Project.versions`."""
        return self.project.versions()

    def rotations(self, v: dict[str, int] | None = None) -> dict[str, float]:
        """Per location whose effective correction carries a heading, the rotation (degrees
        clockwise) its mosaic and DEM are drawn with (:func:`rovermap.localize.run.
        mosaic_rotations`), as JSON keys; recomputed only when the corrections or the
        traverse change (``v``: :meth:`versions`, when the caller has read them)."""
        v = self.versions() if v is None else v
        key = (v["version"], v["traverse_version"])
        if self._rotations is None or self._rotations[0] != key:
            rot = {str(k): round(r, 4)
                   for k, r in sorted(mosaic_rotations(self.project).items())}
            self._rotations = (key, rot)
        return self._rotations[1]

    def placed(self, v: dict[str, int]) -> Any:
        """Where the overlay places the mosaics (``v``: :meth:`versions`): the corrected path,
        without the rotated mosaics (a correction with a heading), which the culling leaves
        out as it works on axis-aligned footprints (placed nowhere, the page draws them
        directly); made once per corrections and traverse version (a dict over Spirit's
        8751 locations costs milliseconds)."""
        key = (v["version"], v["traverse_version"])
        got = self._placed
        if got is not None and got[0] == key:
            return got[1]
        pos, _, _, _ = self.path(v)
        rotated = {int(k) for k in self.rotations(v)}
        placed: Any = pos if not rotated else {
            i: xy for i, xy in enumerate(pos.tolist()) if i not in rotated}
        self._placed = (key, placed)
        return placed

    def path(self, v: dict[str, int] | None = None
             ) -> tuple[np.ndarray, dict[int, tuple[float, float]], Any, int]:
        """(corrected positions, anchors, traverse, version), recomputed only on change
        (``v``: :meth:`versions`, when the caller has read them)."""
        v = self.versions() if v is None else v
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
    site: SiteState = request.app.state.site  # starlette's State is untyped
    return site


def _user(request: Request, body: object = None) -> str:
    """The author of an edit: the authenticated account (a name in a body or header is
    ignored)."""
    return auth.account(request).name


async def _json_body(request: Request) -> dict[str, Any]:
    """The body as a JSON object, size- and depth-limited (prefer :func:`schema.decode` on
    :func:`read_body` with a typed struct)."""
    raw = await read_body(request)
    if schema.depth(raw) > schema.MAX_DEPTH:
        raise InputError(f"request body nested deeper than {schema.MAX_DEPTH} levels")
    try:
        body = json.loads(raw or b"null")
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise InputError(f"malformed JSON body: {exc}") from exc
    if not isinstance(body, dict):
        raise InputError("the request body must be a JSON object")
    return body


async def read_body(request: Request) -> bytes:
    """The raw request body, refused (413) beyond ``settings.max_body`` bytes."""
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
    return b"".join(chunks)


def _int(value: Any, name: str, *, required: bool = True) -> int | None:
    """A path or query parameter as an integer within SQLite's range (digits only)."""
    if value is None and not required:
        return None
    if not isinstance(value, str):
        raise InputError(f"{name} must be an integer, got {value!r}")
    return schema.query_int(value, name)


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
    """``/tiles/<id>/<build>/{z}/{x}/{y}.<ext>`` (:func:`rovermap.layers.tile_url`)."""
    return Layer.from_row(layer).tile_url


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
        "demo_progress": p.get_meta("demo_progress"),  # `rovermap demo` building (cli/demo.py)
        **st.versions(),
    })


def layers(request: Request) -> JSONResponse:
    """The basemap layers top first (highest ``position`` first), as the page and
    ``rovermap basemap list`` show them."""
    rows = sorted(_state(request).project.layers(), key=lambda lay: -int(lay["position"]))
    out = [lay | {"tile_url": _tile_url(lay)} for lay in rows if lay["kind"] != "mosaic"]
    return JSONResponse(out)


async def patch_layer(request: Request) -> JSONResponse:
    body = schema.decode(await read_body(request), schema.LayerPatch)
    fields: dict[str, Any] = {}
    if body.visible is not None:
        fields["visible"] = int(body.visible)
    if body.opacity is not None:
        fields["opacity"] = body.opacity
    if body.position is not None:
        fields["position"] = body.position
    if not fields:
        raise InputError("nothing to change: give visible, opacity or position")
    lay = _state(request).project.update_layer(request.path_params["layer"], **fields)
    _notify(request.app)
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
def traverse(request: Request) -> Response:
    """``GET /api/traverse``: the whole traverse, reported and corrected.  Every page reloads
    it after each change it hears of, so the encoded body is kept per state (corrections,
    traverse and mosaics versions) and sent as is to every page asking for the same one."""
    st = _state(request)
    v = st.versions()
    key = (v["version"], v["traverse_version"], v["mosaics_version"])
    cached = st.traverse_body
    if cached is not None and cached[0] == key:
        return Response(cached[1], media_type="application/json")
    body = bytes(JSONResponse(_traverse_json(st, v)).body)
    st.traverse_body = (key, body)
    return Response(body, media_type="application/json")


def _traverse_json(st: SiteState, v: dict[str, int]) -> dict[str, Any]:
    pos, anchors, trav, version = st.path(v)
    if trav is None:
        return {"version": version, "n": 0, "reported": [], "corrected": [],
                "sol": [], "site": [], "drive": [], "pairs": [], "anchors": {},
                "locations": [], "reference": None, "mosaic_rotations": {}}
    products = (int(m["point"]) for m in st.project.mosaics())
    ref = trav.corrected_xy
    return {
        "version": version,
        "n": len(trav),
        "reported": trav.xy.ravel().tolist(),
        "corrected": pos.ravel().tolist(),
        "sol": trav.sol.tolist(), "site": trav.site.tolist(), "drive": trav.drive.tolist(),
        "pairs": trav.pairs.tolist(),
        "anchors": {str(k): list(v) for k, v in sorted(anchors.items())},
        # the correctable points (rovermap.traverse.locations) and the imported reference
        # path (flat like `corrected`, null where a row has none; null without any)
        "locations": traverse_locations(trav, products).tolist(),
        "reference": None if ref is None else
        [v if math.isfinite(v) else None for v in ref.ravel().tolist()],
        # per anchored location whose correction carries a heading: the rotation (degrees
        # clockwise) its mosaic and DEM are drawn with (rovermap.localize.run.mosaic_rotations)
        "mosaic_rotations": st.rotations(v),
    }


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
        **_reference_offset(p, trav, pos, idx),
        "history": corrections.history(p, idx),
        "meta": p.location_meta(site_no, drive),
        "props": (trav.props[idx] if trav.props else {}),
        "mosaic": None if mosaic is None else {"draw_order": mosaic["draw_order"]},
    })


def _reference_offset(p: Project, trav: Any, pos: np.ndarray, idx: int) -> dict[str, Any]:
    """The imported reference position of point ``idx`` and the corrected position's offset
    from it: east/north site metres and the ground distance on the body's sphere."""
    ref = trav.corrected_xy
    if ref is None or not np.isfinite(ref[idx]).all():
        return {"reference": None, "reference_offset": None}
    dx, dy = (pos[idx] - ref[idx]).tolist()
    ground = None if p.site is None else float(
        p.site.ground_distance(ref[idx, 0], ref[idx, 1], pos[idx, 0], pos[idx, 1]))
    return {"reference": ref[idx].tolist(),
            "reference_offset": {"dx": dx, "dy": dy, "distance_m": ground}}


def _event_json(ev: Any) -> dict[str, Any]:
    return {"id": ev.id, "ts": ev.ts, "user": ev.user, "kind": ev.kind, "point": ev.point,
            "from": list(ev.from_xy) if ev.from_xy else None,
            "to": list(ev.to_xy) if ev.to_xy else None, "target": ev.target,
            "heading_deg": ev.heading_deg, "auto": ev.auto}


_EDIT_BODIES: dict[str, type[schema.Body]] = {
    "move": schema.MoveBody, "reset": schema.ResetBody, "restore": schema.RestoreBody,
    "undo": schema.Edit, "redo": schema.Edit,
}


async def _edit(request: Request, kind: str) -> JSONResponse:
    body = schema.decode(await read_body(request), _EDIT_BODIES[kind])
    kwargs: dict[str, Any] = {}
    if isinstance(body, schema.MoveBody):
        heading = body.heading_deg
        if isinstance(heading, msgspec.UnsetType):  # omitted: keep the anchor's heading
            kwargs["keep_heading"] = True
            heading = None
        kwargs.update(point=body.point, to=(body.x, body.y), heading_deg=heading)
    elif isinstance(body, schema.ResetBody):
        kwargs["point"] = body.point
    elif isinstance(body, schema.RestoreBody):
        kwargs["target"] = body.version
    assert isinstance(body, schema.MoveBody | schema.ResetBody | schema.RestoreBody | schema.Edit)
    p = _state(request).project
    ev = await asyncio.to_thread(
        corrections.append, p, kind, user=_user(request), base_version=body.base_version,
        **kwargs)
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


Versions = dict[str, int]
Change = tuple[str, Versions, Any]
"""A stream item: ``("version", versions, None)`` or ``("correction", versions, {"prev":
version before it, "event": the event})``."""
_COUNTERS = ("version", "traverse_version", "mosaics_version", "layers_version",
             "proposals_version")
POLL_SECONDS = 0.02
"""How often a server on SQLite re-reads the counters when nothing woke it (another process's
commit, the CLI): one indexed read."""
PG_POLL_SECONDS = 0.1
"""The same on PostgreSQL, where another server's commit wakes it at once (LISTEN/NOTIFY)."""
KERNEL_WAIT_SECONDS = 2.0
"""How long a starting server waits for the overlay's compiled plan loop besides (loaded from
numba's cache in about 0.6 s; the first compilation after an install takes about 7 s, in a
child process, and meanwhile plans take the Python loop, with the same results)."""
PRELOAD_WAIT_SECONDS = 5.0
"""How long a starting server waits for the mosaics' masks before it accepts requests (a few
hundred milliseconds for a few hundred mosaics; the rest loads in the background)."""
WARM_CONNECTIONS = 6
"""PostgreSQL connections a server opens at start, idle in the project's pool (about the
worker threads a busy server keeps: asyncio's default executor has ``cpu + 4``)."""
_PING: tuple[Change, str] = (("ping", {}, None), ": keep-alive\n\n")
"""The keep-alive the poller puts in every stream's queue (``settings.sse_keepalive``)."""


def _event_id(v: Versions) -> str:
    """The SSE ``id:`` of a state: its counters, dot-separated (``Last-Event-ID`` parses it)."""
    return ".".join(str(v.get(k, 0)) for k in _COUNTERS)


def _parse_event_id(raw: str | None) -> Versions | None:
    parts = (raw or "").strip().split(".")
    if len(parts) == 4:  # an id from before proposals_version: it had not changed
        parts.append("0")
    if len(parts) != len(_COUNTERS) or not all(p.isdigit() and len(p) < 19 for p in parts):
        return None
    return dict(zip(_COUNTERS, map(int, parts), strict=True))


def _changes(p: Project, last: Versions) -> tuple[Versions, list[Change]]:
    """What happened since ``last``: each correction event (in order), then the new counters
    if anything else changed.  Runs in a worker thread."""
    now = p.versions()
    out: list[Change] = []
    if now["version"] != last.get("version"):
        prev = last.get("version", 0)
        for ev in corrections.events(p, after=prev):
            if ev.id > now["version"]:
                break
            # ``prev``: the version this event follows, so that a page showing exactly that
            # one can apply the event itself instead of reloading the traverse (web/src/sync.js)
            out.append(("correction", {**now, "version": ev.id},
                        {"prev": prev, "event": _event_json(ev)}))
            prev = ev.id
    others = [k for k in _COUNTERS if k != "version"]
    if any(now[k] != last.get(k) for k in others) or (
            not out and now["version"] != last.get("version")):
        out.append(("version", now, None))
    return now, out


def _poll(p: Project, last: Versions) -> tuple[Versions, list[Change], int]:
    """:func:`_changes`, and the accounts' counter (:data:`rovermap.db.accounts.VERSION_KEY`)."""
    now, changes = _changes(p, last)
    return now, changes, accounts.version(p)


def _sse(change: Change) -> str:
    kind, versions, extra = change
    data = versions if extra is None else {**versions, **extra}
    return f"id: {_event_id(versions)}\nevent: {kind}\ndata: {json.dumps(data)}\n\n"


async def _poller(app: Starlette) -> None:
    """Watch the database (other workers, the CLI) and tell every listener about changes,
    each change encoded once for all of them."""
    st: SiteState = app.state.site
    last = await asyncio.to_thread(st.versions)
    guard: auth.Guard | None = getattr(app.state, "guard", None)
    logins = await asyncio.to_thread(accounts.version, st.project)
    poll = POLL_SECONDS if st.project.db_url is None else PG_POLL_SECONDS
    keepalive = app.state.settings.sse_keepalive
    ping_at = time.monotonic() + keepalive
    while True:
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(app.state.wake.wait(), timeout=poll)
        app.state.wake.clear()
        if time.monotonic() >= ping_at:  # one timer for every listener, not one each
            ping_at = time.monotonic() + keepalive
            for q in list(st.listeners):
                q.put_nowait(_PING)
        try:
            now, changes, seen = await asyncio.to_thread(_poll, st.project, last)
        except Exception:
            continue
        last = now
        if seen != logins and guard is not None:  # a logout, removal or new password
            guard.clear()
        logins = seen
        for change in changes:
            item = (change, _sse(change))
            for q in list(st.listeners):
                q.put_nowait(item)


async def stream(request: Request) -> StreamingResponse:
    """``GET /api/stream``: Server-Sent Events, each with an ``id:``.

    A client reconnecting with ``Last-Event-ID`` gets every correction event it missed, once
    each and in order, then the current counters if anything else changed; a new client gets
    the current counters.
    """
    st = _state(request)
    q: asyncio.Queue[tuple[Change, str]] = asyncio.Queue()
    st.listeners.add(q)  # before reading the state: nothing falls between replay and live
    since = _parse_event_id(request.headers.get("last-event-id")
                            or request.query_params.get("last_event_id"))
    if since is None:
        now = await asyncio.to_thread(st.versions)
        backlog: list[Change] = [("version", now, None)]
    else:
        now, backlog = await asyncio.to_thread(_changes, st.project, since)

    async def events() -> AsyncIterator[str]:
        sent = dict(since or now)
        try:
            yield "retry: 1000\n\n"
            for change in backlog:
                sent = change[1]
                yield _sse(change)
            sent = now
            while True:
                items = [await q.get()]  # the poller sends keep-alives (settings.sse_keepalive)
                while not q.empty():  # what queued meanwhile goes out in one write
                    items.append(q.get_nowait())
                out = []
                for change, text in items:
                    kind, versions, _ = change
                    if kind == "ping":
                        if len(items) == 1:
                            out.append(text)
                        continue
                    if kind == "correction" and versions["version"] <= sent["version"]:
                        continue  # already replayed
                    if kind == "version" and versions == sent:
                        continue
                    sent = versions
                    out.append(text)
                if out:
                    yield "".join(out)
        finally:
            st.listeners.discard(q)

    return StreamingResponse(events(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})


def openapi(request: Request) -> JSONResponse:
    """The request bodies' schema (OpenAPI components, from :mod:`.schema`)."""
    return JSONResponse(schema.openapi())


# -- export, mosaics, overlay -----------------------------------------------------------------
#: ``GET /api/export`` flags, the same as ``rovermap export``'s options.
EXPORT_FLAGS = ("original", "locations_only", "reference", "with_reference", "with_places",
                "z_from_dem")


def export(request: Request) -> Response:
    """The traverse as a file download (:func:`rovermap.export.export_bytes`)."""
    fmt = request.query_params.get("format", "geojson")
    if fmt not in ("kml", "geojson", "gpkg", "csv"):
        raise InputError(f"unknown export format {fmt!r} (kml, geojson, gpkg or csv)")
    q = request.query_params
    flags = {name: schema.query_bool(q.get(name), name) for name in EXPORT_FLAGS}
    st = _state(request)
    pos, anchors, _, _ = st.path()
    from ..export import export_bytes

    original = flags.pop("original")
    data, media, filename = export_bytes(st.project, fmt, positions=None if original else pos,
                                         original=original, anchors=anchors, **flags)
    return Response(data, media_type=media,
                    headers={"Content-Disposition": f'attachment; filename="{filename}"'})


def mosaics(request: Request) -> JSONResponse:
    p = _state(request).project
    out = [{"point": m["point"], "draw_order": m["draw_order"], "layer_id": m["layer_id"],
            "info": m["info"], "tile_url": _tile_url({"id": m["layer_id"], "info": m["info"]})}
           for m in p.mosaics()]
    return JSONResponse(out)


async def mosaic_order(request: Request) -> JSONResponse:
    body = schema.decode(await read_body(request), schema.MosaicOrder)
    point = schema.path_int(request.path_params["point"], "point")
    p = _state(request).project
    await asyncio.to_thread(p.set_mosaic_order, point, body.where)
    _notify(request.app)
    return JSONResponse({"ok": True, **_state(request).versions()})


async def overlay(request: Request) -> Response:
    """``GET /api/overlay?z=&x=&y=[&without=]``: the overlay plan of one map tile
    (:func:`rovermap.overlay.overlay_plan`), answered in the overlay's own thread, first come
    first served (:meth:`rovermap.overlay.plan.Overlay.run`: a pool of threads sharing the
    interpreter lock made 64 cold plans at once 1.5-2x slower at the p99), as msgspec JSON."""
    return await _state(request).overlay().run(_overlay, request)


def _overlay(request: Request) -> Response:
    z = schema.query_int(request.query_params.get("z"), "z")
    x = schema.query_int(request.query_params.get("x"), "x")
    y = schema.query_int(request.query_params.get("y"), "y")
    w = request.query_params.get("without")
    without = None if w in (None, "") else _int(w, "without")
    st = _state(request)
    v = st.versions()  # one read for the path, the rotations and the mosaics
    from ..overlay import overlay_plan

    return Response(msgspec.json.encode(overlay_plan(
        st.project, z, x, y, st.placed(v), without=without, service=st.overlay(),
        positions_key=(v["version"], v["traverse_version"]),
        mosaics_version=v["mosaics_version"])), media_type="application/json")


# -- front end: src/rovermap/server/frontend.py (the built bundle, from the package) --------


_FROZEN = threading.Event()


def _freeze_start_up() -> None:
    """Once per process, after the first app's start-up: what start-up made lives as long as
    the process, so it goes out of the collector's sight (``gc.freeze``).  A full collection
    then takes well under a millisecond instead of 44-47 ms (137k objects, 80k of them
    numba's, which loaded the plan kernel; 14 ms without numba), a pause every request in
    flight would wait for.  Later apps in the same process (tests) do not freeze again: what
    they leave behind can still be collected."""
    if not _FROZEN.is_set():
        _FROZEN.set()
        gc.freeze()


def create_app(settings: Settings) -> Any:
    """The ASGI app for the project folder ``settings.data``."""
    project = Project(settings.data, create=True)
    auth.check_exposure(settings.host, project)  # also for `uvicorn --factory` started by hand
    static = settings.static()
    warn_if_missing(static)
    routes = [
        Route("/api/overlay", overlay),  # first: a map view asks for dozens at once
        *frontend_routes(static),
        *wmts_routes, *tilejson_routes, *profile_routes,
        *proposal_routes,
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
        Route("/api/login", auth.login, methods=["POST"]),
        Route("/api/logout", auth.logout, methods=["POST"]),
        Route("/api/me", auth.me),
        Route("/api/auth", auth.check),
        Route("/api/openapi.json", openapi),
    ]

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        task = asyncio.create_task(_poller(app))
        # the mosaics' masks (overlay/plan.py): the first plans are answered from memory,
        # not each from disk while the others wait; a big project goes on in the background
        preload = app.state.site.overlay().preload(project)
        if preload is not None:
            await asyncio.to_thread(preload.join, PRELOAD_WAIT_SECONDS)
        # and the compiled plan loop, which numba loads from its cache meanwhile
        from ..overlay.plan import warm_kernel_soon

        await asyncio.to_thread(warm_kernel_soon().wait, KERNEL_WAIT_SECONDS)
        _freeze_start_up()
        # PostgreSQL connections opened before the first requests need them (db/postgres.py)
        warm = asyncio.create_task(asyncio.to_thread(project.warm, WARM_CONNECTIONS))
        stop = threading.Event()
        if project.db_url is not None:  # other servers' commits wake the poller at once
            from ..db.postgres import listen

            loop = asyncio.get_running_loop()
            threading.Thread(target=listen, name="rovermap-listen", daemon=True, args=(
                project.db_url, lambda: loop.call_soon_threadsafe(app.state.wake.set), stop,
            )).start()
        try:
            yield
        finally:
            stop.set()
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
            with contextlib.suppress(Exception):
                await warm

    app = Starlette(routes=routes, lifespan=lifespan,
                    exception_handlers={RovermapError: rovermap_error,
                                        HTTPException: http_error, Exception: server_error})
    app.state.settings = settings
    app.state.site = SiteState(project)
    app.state.wake = asyncio.Event()
    store = TileStore(project.tiles_dir, settings.tile_cache_mb << 20)
    app.state.tiles = store
    hosts = auth.default_hosts(settings.host, settings.allowed_hosts)
    guard = app.state.guard = auth.Guard(TileMiddleware(app, store), project, hosts)
    return guard
