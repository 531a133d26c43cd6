"""Localization proposals over HTTP (issue 13): suggest, list, accept, reject.

- ``GET /api/proposals[?status=open|accepted|rejected]``: ``{"proposals": [...], "batch":
  {"running", "done", "total", "failed"}, "proposals_version": N}``; each proposal is
  ``{"point", "x", "y", "heading_deg", "rotation_deg", "confidence", "confident", "status",
  "created", "from"}``
  (``from``: where the location is drawn now, for the arrow; ``rotation_deg``: the proposed
  rotation of its mosaic).
- ``POST /api/locations/{point}/suggest`` (body ``{}``): register that location now; returns
  its proposal (also stored, ``open``).
- ``POST /api/proposals/suggest-all`` (body ``{}``): start localizing every location with a
  mosaic in the background (202; one batch at a time, 409 while one runs); ``GET
  /api/proposals`` shows its progress and the proposals as they come.
- ``POST /api/proposals/{point}/accept`` (body ``{"base_version": V}``): an ordinary ``move``
  correction by the authenticated account, marked automatic, with the proposed heading
  (409 when ``V`` is stale, as every edit); ``{"version", "event"}``.
- ``POST /api/proposals/{point}/reject`` (body ``{}``): hide it.

Writes go through the same guard as every other write (JSON content type, this page's
Origin, an editor account when accounts exist: :mod:`rovermap.server.auth`).
"""

from __future__ import annotations

import asyncio
import threading
from typing import Any

from starlette.requests import Request
from starlette.responses import JSONResponse
from starlette.routing import Route

from ..errors import ConflictError, InputError
from ..localize import run
from . import auth, schema


class AcceptBody(schema.Body, frozen=True):
    base_version: schema.Version | None = None


class EmptyBody(schema.Body, frozen=True):
    pass


class _Batch:
    """The one background "suggest all" of this process."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.running = False
        self.done = 0
        self.total = 0
        self.failed: list[tuple[int, str]] = []

    def json(self) -> dict[str, Any]:
        return {"running": self.running, "done": self.done, "total": self.total,
                "failed": [{"point": p, "error": e} for p, e in self.failed]}


_BATCHES: dict[int, _Batch] = {}


def _batch(request: Request) -> _Batch:
    return _BATCHES.setdefault(id(request.app), _Batch())


def _project(request: Request) -> Any:
    return request.app.state.site.project


def _notify(request: Request) -> None:
    wake = getattr(request.app.state, "wake", None)
    if wake is not None:
        wake.set()


async def _body(request: Request, cls: type[schema.T]) -> schema.T:
    from .app import read_body

    raw = await read_body(request)
    return schema.decode(raw or b"{}", cls)


def _point(request: Request) -> int:
    v = schema.query_int(str(request.path_params["point"]), "point")
    return int(v)


def list_proposals(request: Request) -> JSONResponse:
    status = request.query_params.get("status")
    project = _project(request)
    version = run.proposals_version(project)  # read first: the list is at least this new
    props = run.proposals(project, status=status)
    return JSONResponse({"proposals": props, "batch": _batch(request).json(),
                         "proposals_version": version})


async def suggest(request: Request) -> JSONResponse:
    await _body(request, EmptyBody)
    p = _point(request)
    project = _project(request)
    props, failed = await asyncio.to_thread(run.localize_points, project, [p])
    if failed:
        raise InputError(f"location {p}: {failed[0][1]}")
    got = {q["point"]: q for q in run.proposals(project)}
    _notify(request)
    return JSONResponse(got.get(p, props[0]))


async def suggest_all(request: Request) -> JSONResponse:
    await _body(request, EmptyBody)
    b = _batch(request)
    project = _project(request)
    with b.lock:
        if b.running:
            from .. import corrections

            raise ConflictError("a suggest-all batch is already running",
                                current_version=corrections.version(project))
        b.running, b.done, b.failed = True, 0, []
        b.total = len(project.mosaics())

    def work() -> None:
        def one(_prop: dict[str, Any]) -> None:
            b.done += 1

        try:
            _, failed = run.localize_points(project, None, on_result=one)
            b.failed = failed
        finally:
            b.running = False

    threading.Thread(target=work, name="rovermap-suggest-all", daemon=True).start()
    return JSONResponse(b.json(), status_code=202)


async def accept(request: Request) -> JSONResponse:
    body = await _body(request, AcceptBody)
    p = _point(request)
    user = auth.account(request).name
    ev = await asyncio.to_thread(run.accept, _project(request), p, user=user,
                                 base_version=body.base_version)
    _notify(request)
    return JSONResponse({"version": ev.id, "event": {
        "id": ev.id, "ts": ev.ts, "user": ev.user, "kind": ev.kind, "point": ev.point,
        "from": list(ev.from_xy) if ev.from_xy else None,
        "to": list(ev.to_xy) if ev.to_xy else None, "heading_deg": ev.heading_deg,
        "auto": ev.auto}})


async def reject(request: Request) -> JSONResponse:
    await _body(request, EmptyBody)
    p = _point(request)
    await asyncio.to_thread(run.reject, _project(request), p)
    _notify(request)
    return JSONResponse({"point": p, "status": "rejected"})


routes = [
    Route("/api/proposals", list_proposals),
    Route("/api/proposals/suggest-all", suggest_all, methods=["POST"]),
    Route("/api/locations/{point}/suggest", suggest, methods=["POST"]),
    Route("/api/proposals/{point}/accept", accept, methods=["POST"]),
    Route("/api/proposals/{point}/reject", reject, methods=["POST"]),
]
