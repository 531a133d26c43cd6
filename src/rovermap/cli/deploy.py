"""`rovermap deploy nginx`: configuration for serving a project to a team."""

from __future__ import annotations

import os
from pathlib import Path

import click

from ..deploy import nginx_config
from .options import handle_errors, main, project_path


@main.group()
def deploy() -> None:
    """Write deployment configuration for a team server."""


@deploy.command("nginx")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Where to write the configuration (default DATA/nginx/nginx.conf).")
@click.option("--listen", default="127.0.0.1:8080", show_default=True,
              help="nginx listen address.")
@click.option("--upstream", default="127.0.0.1:8000", show_default=True,
              help="Address of `rovermap serve`.")
@click.option("--user", default=None, help="Unix user for nginx's worker processes.")
@click.option("--server-only", is_flag=True,
              help="Only the http-level block, to include in an existing nginx.")
@click.pass_context
@handle_errors
def nginx(ctx: click.Context, output: Path | None, listen: str, upstream: str,
          user: str | None, server_only: bool) -> None:
    """nginx serves the tile pyramids directly and proxies the rest to the app."""
    data = project_path(ctx)
    prefix = (data / "nginx").resolve()
    out = output or prefix / "nginx.conf"
    text = nginx_config(data, listen=listen, upstream=upstream, prefix=prefix, conf=out,
                        server_only=server_only, user=user)
    prefix.mkdir(parents=True, exist_ok=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, out)
    click.echo(f"wrote {out}\nstart it with: nginx -p {prefix} -c {out}")
