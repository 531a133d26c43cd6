"""`rovermap serve`: the tile server and map for the project folder."""

from __future__ import annotations

import os

import click

from .options import handle_errors, main, open_project


@main.command()
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Listen address (127.0.0.1: this machine only).")
@click.option("--port", default=8000, show_default=True, type=int)
@click.option("--workers", default=min(2, os.cpu_count() or 1), show_default=True,
              type=click.IntRange(1, 64),
              help="Worker processes (tile throughput scales with cores).")
@click.option("--allowed-host", "allowed_hosts", multiple=True, metavar="NAME",
              help="A Host name clients may use besides the listen address and localhost "
                   "(repeatable; e.g. the name behind your proxy).")
@click.option("--forwarded-allow-ips", default=None, metavar="IPS",
              help="Proxies (comma-separated addresses or networks, '*' for any) whose "
                   "X-Forwarded-Proto/-For headers are trusted, e.g. the nginx host of "
                   "`rovermap deploy nginx` [default: $FORWARDED_ALLOW_IPS or 127.0.0.1].")
@click.option("--db", "db", default=None, metavar="URL",
              help="Keep the corrections, layers and accounts in this PostgreSQL database "
                   "(postgresql://...; default: the project's own, see `rovermap db copy`).")
@click.pass_context
@handle_errors
def serve(ctx: click.Context, host: str, port: int, workers: int,
          allowed_hosts: tuple[str, ...], forwarded_allow_ips: str | None,
          db: str | None) -> None:
    """Serve the map, the tiles and the API of the project folder.

    Without accounts (`rovermap users add`) it listens on this machine only and every edit is
    signed with your login name; to listen on the network, add accounts first.
    """
    from ..server import serve as run

    if db is not None:
        os.environ["ROVERMAP_DB"] = db  # every worker opens the project on it
    project = open_project(ctx, create=False)
    project.close()
    run(project.root, host, port, workers=workers, allowed_hosts=allowed_hosts,
        forwarded_allow_ips=forwarded_allow_ips)
