"""Deployment configuration for teams: nginx serves the pyramids, the app serves the rest.

The pyramids are plain static files, so nginx (or any web server) can serve them directly at
full speed; only ``/api/...`` and the front end are proxied to ``rovermap serve``.
"""

from __future__ import annotations

from pathlib import Path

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
    upstream rovermap_app {{ server {upstream}; keepalive 32; }}
    server {{
        listen {listen};
        server_name _;
        client_max_body_size 64k;
        # Tiles: only layer/z/x/y.ext names, straight from the pyramid folders.
        location ~ "^/tiles/([A-Za-z0-9_-]+)/([0-9]+)/([0-9]+)/([0-9]+)\\.(webp|jpeg|jpg|png)$" {{
            root {tiles_parent};
            etag on;
            add_header Cache-Control "public, max-age=31536000, immutable";
            try_files $uri =404;
        }}
        location /tiles/ {{ return 404; }}
        location = /api/stream {{
            proxy_pass http://rovermap_app;
            proxy_http_version 1.1;
            proxy_set_header Connection "";
            proxy_buffering off;
            proxy_read_timeout 1h;
        }}
        location / {{
            proxy_pass http://rovermap_app;
            proxy_http_version 1.1;
            proxy_set_header Connection "";
            proxy_set_header Host $host;
            proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for;
        }}
    }}"""


def nginx_config(data: Path, *, listen: str = "127.0.0.1:8080",
                 upstream: str = "127.0.0.1:8000", prefix: Path | None = None,
                 conf: Path | None = None, server_only: bool = False,
                 user: str | None = None) -> str:
    """An nginx configuration serving ``data``'s tiles and proxying the rest to ``upstream``.

    With ``server_only`` only the ``http``-level block is returned, to include in an existing
    nginx; otherwise a complete configuration runnable as ``nginx -p PREFIX -c CONF``.
    """
    data = Path(data).resolve()
    prefix = Path(prefix or data / "nginx").resolve()
    server = _SERVER.format(listen=listen, upstream=upstream, tiles_parent=data,
                            prefix=prefix)
    if server_only:
        return server + "\n"
    return _TEMPLATE.format(data=data, prefix=prefix, conf=conf or prefix / "nginx.conf",
                            server=server, user=f"user {user};\n" if user else "")
