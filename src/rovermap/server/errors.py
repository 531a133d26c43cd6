"""One table maps library exceptions to HTTP status codes (the server's only error policy)."""

from __future__ import annotations

from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import JSONResponse, Response

from ..errors import (
    ConflictError,
    DiskSpaceError,
    InputError,
    InputNotFoundError,
    NotFoundError,
    RovermapError,
)

STATUS_CODES: dict[type[Exception], int] = {
    InputError: 400,
    InputNotFoundError: 404,
    NotFoundError: 404,
    ConflictError: 409,
    DiskSpaceError: 507,
    RovermapError: 500,
}


class PayloadTooLargeError(RovermapError):
    """The request body is larger than the server accepts."""


STATUS_CODES[PayloadTooLargeError] = 413


class ForbiddenError(RovermapError):
    """The account lacks the role an action needs."""


STATUS_CODES[ForbiddenError] = 403


def status_for(exc: Exception) -> int:
    for cls in type(exc).__mro__:
        if cls in STATUS_CODES:
            return STATUS_CODES[cls]
    return 500


async def rovermap_error(request: Request, exc: Exception) -> JSONResponse:
    body: dict[str, object] = {"error": str(exc)}
    if isinstance(exc, ConflictError):
        body["current_version"] = exc.current_version
    return JSONResponse(body, status_code=status_for(exc))


async def http_error(request: Request, exc: Exception) -> Response:
    """Starlette's own 4xx (no route: 404, wrong method: 405, ...) as JSON like every other."""
    assert isinstance(exc, HTTPException)
    if exc.status_code in (204, 304):
        return Response(status_code=exc.status_code, headers=exc.headers)
    detail = exc.detail
    if exc.status_code == 404:
        detail = f"nothing at {request.url.path[:200]}"
    elif exc.status_code == 405:
        detail = f"{request.method} is not allowed on {request.url.path[:200]}"
    return JSONResponse({"error": detail}, status_code=exc.status_code, headers=exc.headers)


async def server_error(request: Request, exc: Exception) -> JSONResponse:
    """The last resort (a bug): a JSON 500 naming the exception type, not its details."""
    return JSONResponse({"error": f"internal error ({type(exc).__name__}); see the server log"},
                        status_code=500)
