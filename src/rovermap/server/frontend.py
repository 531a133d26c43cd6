"""The map page, served from the package: ``rovermap/server/static/`` (built by ``npm run build``).

The front end is bundled at build time (``web/build.mjs``, esbuild): ``static/index.html`` and
content-hashed ``static/assets/main-<hash>.js`` / ``ol-<hash>.css`` with their source maps.  The
wheel carries that folder as package data; an editable install finds the same folder in the
source tree after ``make web``.  It is located with :mod:`importlib.resources`, never as a path
relative to a checkout, and ``node_modules`` is never served.

``GET /`` is ``index.html`` (``Cache-Control: no-cache``: revalidated by ETag, so a rebuilt
front end shows at the next load); ``GET /assets/...`` are immutable (their names change when
their content does).  A pre-compressed ``<file>.gz`` beside an asset is sent to clients that
accept gzip.
"""

from __future__ import annotations

import importlib.resources
import os
import sys
from pathlib import Path
from typing import Any

from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import BaseRoute, Mount, Route
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

BUILD_HINT = "build it with `make web` (or `cd web && npm ci && npm run build`)"


def package_static() -> Path:
    """The ``static`` folder of the installed ``rovermap.server`` package (may not exist)."""
    res = importlib.resources.files("rovermap.server").joinpath("static")
    return Path(str(res))


def frontend_problem(static: Path) -> str | None:
    """Why the map page cannot be served from ``static``, or None when it can.

    Examples
    --------
    >>> frontend_problem(Path("/nonexistent")).startswith("the front end is not built")
    True
    """
    index = static / "index.html"
    if not index.is_file():
        return f"the front end is not built: {index} is missing; {BUILD_HINT}"
    if not (static / "assets").is_dir():
        return f"the front end is incomplete: {static / 'assets'} is missing; {BUILD_HINT}"
    return None


def warn_if_missing(static: Path) -> bool:
    """Print a warning on stderr when the front end is missing; True when it is there."""
    problem = frontend_problem(static)
    if problem is None:
        return True
    print(f"rovermap: warning: {problem}. The API and tiles are served; the map page is not.",
          file=sys.stderr, flush=True)
    return False


class AssetFiles(StaticFiles):
    """Immutable hashed assets; ``<file>.gz`` when it exists and the client accepts gzip."""

    cache_control = "public, max-age=31536000, immutable"

    def file_response(self, full_path: str | os.PathLike[str], stat_result: os.stat_result,
                      scope: Scope, status_code: int = 200) -> Response:
        gz = f"{full_path}.gz"
        accepts = any(k == b"accept-encoding" and b"gzip" in v for k, v in scope["headers"])
        if accepts and os.path.isfile(gz):
            resp: Response = FileResponse(gz, stat_result=os.stat(gz), status_code=status_code,
                                          media_type=_media(str(full_path)))
            resp.headers["Content-Encoding"] = "gzip"
            resp.headers["Vary"] = "Accept-Encoding"
        else:
            resp = super().file_response(full_path, stat_result, scope, status_code)
        resp.headers["Cache-Control"] = self.cache_control
        return resp


def _media(path: str) -> str:
    if path.endswith(".js"):
        return "text/javascript; charset=utf-8"
    if path.endswith(".css"):
        return "text/css; charset=utf-8"
    if path.endswith(".map"):
        return "application/json"
    return "application/octet-stream"


def frontend_routes(static: Path) -> list[BaseRoute]:
    """``/`` (the page) and ``/assets`` (the bundles) from the built folder ``static``."""

    def index(request: Request) -> Response:
        problem = frontend_problem(static)
        if problem is not None:
            return JSONResponse({"error": problem}, status_code=404)
        return FileResponse(static / "index.html", headers={"Cache-Control": "no-cache"})

    routes: list[BaseRoute] = [Route("/", index)]
    assets = static / "assets"
    if assets.is_dir():
        routes.append(Mount("/assets", AssetFiles(directory=assets)))
    return routes


def describe(static: Path) -> dict[str, Any]:
    """Where the front end comes from (for the start-up line and tests)."""
    return {"static": str(static), "built": frontend_problem(static) is None}
