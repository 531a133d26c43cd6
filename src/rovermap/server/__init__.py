"""The tile server: an ASGI app (Starlette on uvicorn) over one project folder."""

from __future__ import annotations

import os
from pathlib import Path

from .settings import Settings


def app_factory() -> object:
    """Factory for ``uvicorn --factory`` (workers > 1): settings from ``ROVERMAP_*``."""
    from .app import create_app

    return create_app(Settings.from_env())


def serve(data: Path, host: str = "127.0.0.1", port: int = 8000, *, workers: int = 1,
          log_level: str = "warning") -> None:
    """Serve the project folder ``data`` until interrupted."""
    import uvicorn

    settings = Settings.from_env(data, host=host, port=port)
    print(f"rovermap: serving {data} on http://{host}:{port}/", flush=True)
    if workers > 1:
        os.environ["ROVERMAP_DATA"] = str(Path(data).resolve())
        uvicorn.run("rovermap.server:app_factory", factory=True, host=host, port=port,
                    workers=workers, log_level=log_level, access_log=False)
        return
    from .app import create_app

    uvicorn.run(create_app(settings), host=host, port=port, log_level=log_level,
                access_log=False)
