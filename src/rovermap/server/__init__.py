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
          log_level: str = "warning", allowed_hosts: tuple[str, ...] = (),
          forwarded_allow_ips: str | None = None) -> None:
    """Serve the project folder ``data`` until interrupted.

    Refuses (:class:`~.auth.ExposureError`) to listen beyond loopback when the project has no
    accounts; ``allowed_hosts`` are Host names accepted besides the bind address and localhost.
    ``forwarded_allow_ips`` (comma-separated addresses or networks, ``*`` for any) are the
    proxies whose ``X-Forwarded-Proto``/``-For`` are believed (uvicorn's default:
    ``$FORWARDED_ALLOW_IPS`` or 127.0.0.1): behind them a request that came over https gets a
    ``Secure`` session cookie and is checked against an ``https://`` Origin.
    """
    import uvicorn

    from ..project import Project
    from .auth import check_exposure

    project = Project(data, create=False)
    check_exposure(host, project)
    project.close()
    settings = Settings.from_env(data, host=host, port=port,
                                 allowed_hosts=tuple(allowed_hosts) or None)
    print(f"rovermap: serving {data} on http://{host}:{port}/", flush=True)
    if workers > 1:
        os.environ["ROVERMAP_DATA"] = str(Path(data).resolve())
        os.environ["ROVERMAP_HOST"] = host
        os.environ["ROVERMAP_ALLOWED_HOSTS"] = ",".join(settings.allowed_hosts)
        uvicorn.run("rovermap.server:app_factory", factory=True, host=host, port=port,
                    workers=workers, log_level=log_level, access_log=False,
                    forwarded_allow_ips=forwarded_allow_ips)
        return
    from .app import create_app

    uvicorn.run(create_app(settings), host=host, port=port, log_level=log_level,
                access_log=False, forwarded_allow_ips=forwarded_allow_ips)
