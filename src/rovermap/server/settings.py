"""One typed settings object, read from ``ROVERMAP_*`` environment variables.

Sample (all optional)::

    ROVERMAP_DATA=./rovermap-data     # project folder
    ROVERMAP_HOST=127.0.0.1           # listen address; never 0.0.0.0 unless you mean it
    ROVERMAP_PORT=8000
    ROVERMAP_STATIC_DIR=...           # a built front end (index.html, assets/); default: the
                                      # package's rovermap/server/static (npm run build)
    ROVERMAP_TILE_CACHE_MB=256        # in-memory tile cache per worker
    ROVERMAP_MAX_BODY=65536           # largest accepted JSON request body, bytes
    ROVERMAP_SSE_KEEPALIVE=15         # seconds between keep-alive comments on /api/stream

``ROVERMAP_WEB_DIR`` (the unbundled source folder of earlier versions) is no longer read: the
front end is always the built one.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Settings:
    data: Path
    host: str = "127.0.0.1"
    port: int = 8000
    static_dir: Path | None = None
    """The built front end; None: the package's ``static`` folder (see :mod:`.frontend`)."""
    tile_cache_mb: int = 256
    max_body: int = 65536
    sse_keepalive: float = 15.0
    """Seconds between the keep-alive comments every ``/api/stream`` gets (proxies close
    connections idle for long; nginx's default is 60 s)."""
    allowed_hosts: tuple[str, ...] = ()
    """Host names accepted besides the bind address and localhost (H4: --allowed-host)."""

    @classmethod
    def from_env(cls, data: Path | None = None, **overrides: object) -> Settings:
        env = os.environ
        static = env.get("ROVERMAP_STATIC_DIR")
        s = cls(
            data=Path(data or env.get("ROVERMAP_DATA", "rovermap-data")),
            host=env.get("ROVERMAP_HOST", "127.0.0.1"),
            port=int(env.get("ROVERMAP_PORT", "8000")),
            static_dir=Path(static) if static else None,
            tile_cache_mb=int(env.get("ROVERMAP_TILE_CACHE_MB", "256")),
            max_body=int(env.get("ROVERMAP_MAX_BODY", "65536")),
            sse_keepalive=float(env.get("ROVERMAP_SSE_KEEPALIVE", "15")),
            allowed_hosts=tuple(h for h in env.get("ROVERMAP_ALLOWED_HOSTS", "").split(",") if h),
        )
        return cls(**{**s.__dict__, **{k: v for k, v in overrides.items() if v is not None}})

    def static(self) -> Path:
        """The folder the map page is served from."""
        if self.static_dir is not None:
            return self.static_dir
        from .frontend import package_static

        return package_static()
