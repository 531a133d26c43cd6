"""One typed settings object, read from ``ROVERMAP_*`` environment variables.

Sample (all optional)::

    ROVERMAP_DATA=./rovermap-data     # project folder
    ROVERMAP_HOST=127.0.0.1           # listen address; never 0.0.0.0 unless you mean it
    ROVERMAP_PORT=8000
    ROVERMAP_WEB_DIR=./web            # front-end folder (index.html, src/, node_modules/)
    ROVERMAP_TILE_CACHE_MB=256        # in-memory tile cache per worker
    ROVERMAP_MAX_BODY=65536           # largest accepted JSON request body, bytes
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

_REPO_WEB = Path(__file__).resolve().parents[3] / "web"


@dataclass(frozen=True)
class Settings:
    data: Path
    host: str = "127.0.0.1"
    port: int = 8000
    web_dir: Path = _REPO_WEB
    tile_cache_mb: int = 256
    max_body: int = 65536

    @classmethod
    def from_env(cls, data: Path | None = None, **overrides: object) -> Settings:
        env = os.environ
        s = cls(
            data=Path(data or env.get("ROVERMAP_DATA", "rovermap-data")),
            host=env.get("ROVERMAP_HOST", "127.0.0.1"),
            port=int(env.get("ROVERMAP_PORT", "8000")),
            web_dir=Path(env.get("ROVERMAP_WEB_DIR", str(_REPO_WEB))),
            tile_cache_mb=int(env.get("ROVERMAP_TILE_CACHE_MB", "256")),
            max_body=int(env.get("ROVERMAP_MAX_BODY", "65536")),
        )
        return cls(**{**s.__dict__, **{k: v for k, v in overrides.items() if v is not None}})
