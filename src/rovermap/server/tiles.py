"""The tile fast path: a raw ASGI handler for ``GET /tiles/<layer>/<build>/<z>/<x>/<y>.<ext>``.

Tiles are the bulk of the traffic (a map view pulls dozens per pan), so they bypass routing,
thread pools and response classes: the path is split and validated in place, the file is read
with one ``os.read`` into a bounded in-memory LRU, and the bytes go out in one ``send``.  Only
names matching ``[A-Za-z0-9_-]+`` and decimal integers ever reach the file system, so ``..``,
encoded slashes and absolute paths cannot name a file outside ``DATA/tiles`` (they are 404).

Caching: a URL names one build of a layer (:func:`rovermap.layers.tile_url`), and a build's
files never change (a rebuilt layer is a new build, under new URLs, and its old build folder is
deleted, so old URLs become 404, never new bytes).  So responses carry ``Cache-Control: public,
max-age=31536000, immutable`` and an ``ETag`` from the file's size and mtime, ``If-None-Match``
gets a 304, and the in-memory LRU never needs invalidating.  URLs without a build (the layout
before builds, ``/tiles/<layer>/<z>/<x>/<y>.<ext>``) are 404; the build ``0`` names a pyramid
stored straight in ``DATA/tiles/<layer>/`` (:data:`rovermap.layers.LEGACY_BUILD`).
"""

from __future__ import annotations

import os
import re
from collections import OrderedDict
from pathlib import Path

from starlette.types import ASGIApp, Receive, Scope, Send

from ..layers import LEGACY_BUILD, is_build_id

_NAME = re.compile(r"^[A-Za-z0-9_-]{1,128}$")
MEDIA = {"webp": b"image/webp", "jpeg": b"image/jpeg", "jpg": b"image/jpeg", "png": b"image/png",
         "json": b"application/json"}
_CACHE_CONTROL = b"public, max-age=31536000, immutable"


class TileStore:
    """Validated, cached reads of tile files under one folder."""

    def __init__(self, root: Path, cache_bytes: int = 256 << 20) -> None:
        self.root = Path(root).resolve()
        self.cache: OrderedDict[str, tuple[bytes, bytes]] = OrderedDict()
        self.cache_bytes = cache_bytes
        self.used = 0

    def resolve(self, path: str) -> tuple[str, str] | None:
        """``/tiles/a/b123/1/2/3.webp`` -> (cache key, file path), or None when not a tile
        path of a build (see the module docstring)."""
        parts = path.split("/")
        # ['', 'tiles', layer, build, z, x, 'y.ext']
        if len(parts) != 7 or parts[1] != "tiles":
            return None
        layer, build, z, x, last = parts[2], parts[3], parts[4], parts[5], parts[6]
        y, dot, ext = last.partition(".")
        if not dot or ext not in MEDIA or ext == "json":
            return None
        if not (_NAME.match(layer) and is_build_id(build) and z.isdigit() and x.isdigit()
                and y.isdigit()):
            return None
        if len(z) > 3 or len(x) > 9 or len(y) > 9:
            return None
        folder = f"{self.root}/{layer}" if build == LEGACY_BUILD else \
            f"{self.root}/{layer}/{build}"
        return path, f"{folder}/{int(z)}/{int(x)}/{int(y)}.{ext}"

    def get(self, key: str, file: str) -> tuple[bytes, bytes] | None:
        """(body, etag) of a tile, or None when it does not exist."""
        hit = self.cache.get(key)
        if hit is not None:
            self.cache.move_to_end(key)
            return hit
        try:
            fd = os.open(file, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        except OSError:
            return None
        try:
            st = os.fstat(fd)
            body = os.read(fd, st.st_size) if st.st_size else b""
        finally:
            os.close(fd)
        etag = f'"{st.st_size:x}-{st.st_mtime_ns:x}"'.encode()
        item = (body, etag)
        if len(body) < self.cache_bytes // 16:
            self.cache[key] = item
            self.used += len(body)
            while self.used > self.cache_bytes and self.cache:
                _, (b, _) = self.cache.popitem(last=False)
                self.used -= len(b)
        return item

    def invalidate(self, layer: str | None = None) -> None:
        """Drop cached tiles (of one layer, or all), to free memory after a layer is removed
        (a rebuilt layer needs none: its URLs are new)."""
        if layer is None:
            self.cache.clear()
            self.used = 0
            return
        prefix = f"/tiles/{layer}/"
        for k in [k for k in self.cache if k.startswith(prefix)]:
            self.used -= len(self.cache.pop(k)[0])


_NOT_FOUND = b'{"error": "no such tile"}'


class TileMiddleware:
    """ASGI middleware answering tile requests itself and passing everything else on."""

    def __init__(self, app: ASGIApp, store: TileStore) -> None:
        self.app = app
        self.store = store

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not scope["path"].startswith("/tiles/"):
            await self.app(scope, receive, send)
            return
        method = scope["method"]
        if method not in ("GET", "HEAD"):
            await _respond(send, 405, b'{"error": "method not allowed"}', b"application/json")
            return
        # An encoded slash or dot-dot in the raw path is never a tile.
        raw = scope.get("raw_path") or b""
        if b"%" in raw or b".." in raw:
            await _respond(send, 404, _NOT_FOUND, b"application/json")
            return
        resolved = self.store.resolve(scope["path"])
        item = self.store.get(*resolved) if resolved else None
        if item is None:
            await _respond(send, 404, _NOT_FOUND, b"application/json")
            return
        body, etag = item
        inm = None
        for k, v in scope["headers"]:
            if k == b"if-none-match":
                inm = v
                break
        ext = resolved[1].rsplit(".", 1)[1] if resolved else "webp"
        headers = [(b"content-type", MEDIA[ext]), (b"etag", etag),
                   (b"cache-control", _CACHE_CONTROL)]
        if inm is not None and (inm == etag or inm == b"*"):
            await send({"type": "http.response.start", "status": 304, "headers": headers})
            await send({"type": "http.response.body", "body": b""})
            return
        headers.append((b"content-length", str(len(body)).encode()))
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": b"" if method == "HEAD" else body})


async def _respond(send: Send, status: int, body: bytes, media: bytes) -> None:
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", media),
                            (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})
