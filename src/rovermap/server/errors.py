"""One table maps library exceptions to HTTP status codes (the server's only error policy)."""

from __future__ import annotations

from starlette.requests import Request
from starlette.responses import JSONResponse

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
