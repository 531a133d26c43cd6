"""Deployment configuration for teams: nginx serves the pyramids, the app serves the rest.

The pyramids are plain static files, so nginx (or any web server) can serve them directly at
full speed; only ``/api/...`` and the front end are proxied to ``rovermap serve`` (one or
several processes sharing a PostgreSQL database: ``upstream`` lists them all).  The ``Host``
header is passed on with its port (``$http_host``) so the app's Host allow-list and same-origin
write check see what the browser used, and ``X-Forwarded-Proto`` so session cookies are
``Secure`` behind https (``rovermap serve`` believes it from 127.0.0.1 by default; an nginx
on another host must be named with ``serve --forwarded-allow-ips``).  When the project has
accounts, every tile request is first checked by the app (``auth_request`` to ``/api/auth``):
tiles are not public either.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from .errors import InputError

_TEMPLATE = """\
# Written by `rovermap deploy nginx` for the project folder {data}.
# Run with:  nginx -p {prefix} -c {conf}
{user}worker_processes auto;
pid {prefix}/nginx.pid;
error_log {prefix}/error.log warn;
events {{ worker_connections 4096; }}
http {{
{server}
}}
"""

_SERVER = """\
    access_log off;
    sendfile on;
    tcp_nopush on;
    client_body_temp_path {prefix}/client_body;
    proxy_temp_path {prefix}/proxy;
    fastcgi_temp_path {prefix}/fastcgi;
    uwsgi_temp_path {prefix}/uwsgi;
    scgi_temp_path {prefix}/scgi;
    types {{ image/webp webp; image/jpeg jpeg jpg; image/png png; application/json json; }}
    upstream rovermap_app {{ {servers} keepalive 32; }}
    server {{
        listen {listen};
        server_name _;
        client_max_body_size 64k;
        # Tiles: only layer/build/z/x/y.ext names, straight from the pyramid folders (a build
        # folder never changes: rovermap.layers); build 0 is a pyramid made before build ids.
        location ~ "^/tiles/[A-Za-z0-9_-]+/(b[0-9a-z]+|0)/[0-9]+/[0-9]+/[0-9]+\\.(webp|jpe?g|png)$"
        {{
{auth}            root {tiles_parent};
            rewrite "^(/tiles/[A-Za-z0-9_-]+)/0/(.*)$" $1/$2 break;
            etag on;
            add_header Cache-Control "public, max-age=31536000, immutable";
            try_files $uri =404;
        }}
        location /tiles/ {{ return 404; }}
        location = /api/stream {{
            proxy_pass http://rovermap_app;
            proxy_http_version 1.1;
            proxy_set_header Connection "";
            proxy_set_header Host $http_host;
            proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for;
            proxy_set_header X-Forwarded-Proto $scheme;
            proxy_buffering off;
            proxy_read_timeout 1h;
        }}
        location / {{
            proxy_pass http://rovermap_app;
            proxy_http_version 1.1;
            proxy_set_header Connection "";
            proxy_set_header Host $http_host;
            proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for;
            proxy_set_header X-Forwarded-Proto $scheme;
        }}
{auth_location}    }}"""

_AUTH = "            auth_request /_rovermap_auth;\n"
_AUTH_LOCATION = """\
        location = /_rovermap_auth {
            internal;
            proxy_pass http://rovermap_app/api/auth;
            proxy_pass_request_body off;
            proxy_set_header Content-Length "";
            proxy_set_header Host $http_host;
            proxy_set_header X-Forwarded-Proto $scheme;
        }
"""


def nginx_config(data: Path, *, listen: str = "127.0.0.1:8080",
                 upstream: str | Sequence[str] = "127.0.0.1:8000", prefix: Path | None = None,
                 conf: Path | None = None, server_only: bool = False,
                 user: str | None = None, auth: bool = False) -> str:
    """An nginx configuration serving ``data``'s tiles and proxying the rest to ``upstream``
    (one ``host:port`` or several, balanced).

    With ``server_only`` only the ``http``-level block is returned, to include in an existing
    nginx; otherwise a complete configuration runnable as ``nginx -p PREFIX -c CONF``.  With
    ``auth`` (the project has accounts) nginx asks the app before sending a tile.
    """
    data = Path(data).resolve()
    prefix = Path(prefix or data / "nginx").resolve()
    ups = [upstream] if isinstance(upstream, str) else list(upstream)
    if not ups:
        raise InputError("give at least one --upstream (the address of `rovermap serve`)")
    for u in ups:
        if not u or any(c in u for c in " ;{}\n\t#"):
            raise InputError(f"upstream {u!r} is not a host:port")
    server = _SERVER.format(listen=listen, servers=" ".join(f"server {u};" for u in ups),
                            tiles_parent=data, prefix=prefix, auth=_AUTH if auth else "",
                            auth_location=_AUTH_LOCATION if auth else "")
    if server_only:
        return server + "\n"
    return _TEMPLATE.format(data=data, prefix=prefix, conf=conf or prefix / "nginx.conf",
                            server=server, user=f"user {user};\n" if user else "")
