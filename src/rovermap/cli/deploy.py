"""`rovermap deploy nginx`: configuration for serving a project to a team."""

from __future__ import annotations

import os
from pathlib import Path

import click

from ..deploy import nginx_config
from .options import (
    check_output,
    handle_errors,
    main,
    open_project,
    overwrite_option,
    project_path,
)


@main.group()
def deploy() -> None:
    """Write deployment configuration for a team server."""


@deploy.command("nginx")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Where to write the configuration (default DATA/nginx/nginx.conf).")
@click.option("--listen", default="127.0.0.1:8080", show_default=True,
              help="nginx listen address.")
@click.option("--upstream", "upstreams", multiple=True, default=("127.0.0.1:8000",),
              show_default=True,
              help="Address of `rovermap serve` (repeat for several processes or hosts sharing "
                   "one PostgreSQL database).")
@click.option("--user", default=None, help="Unix user for nginx's worker processes.")
@click.option("--server-only", is_flag=True,
              help="Only the http-level block, to include in an existing nginx.")
@overwrite_option
@click.pass_context
@handle_errors
def nginx(ctx: click.Context, output: Path | None, listen: str, upstreams: tuple[str, ...],
          user: str | None, server_only: bool, overwrite: bool) -> None:
    """nginx serves the tile pyramids directly and proxies the rest to the app."""
    from ..db.accounts import has_accounts

    data = project_path(ctx)
    prefix = (data / "nginx").resolve()
    out = output or prefix / "nginx.conf"
    check_output(out, overwrite)  # an existing configuration needs --overwrite
    project = open_project(ctx, create=False)
    auth = has_accounts(project)
    project.close()
    text = nginx_config(data, listen=listen, upstream=upstreams, prefix=prefix, conf=out,
                        server_only=server_only, user=user, auth=auth)
    prefix.mkdir(parents=True, exist_ok=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, out)
    click.echo(f"wrote {out}\nstart it with: nginx -p {prefix} -c {out}")
