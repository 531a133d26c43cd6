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
@click.pass_context
@handle_errors
def serve(ctx: click.Context, host: str, port: int, workers: int) -> None:
    """Serve the map, the tiles and the API of the project folder."""
    from ..server import serve as run

    project = open_project(ctx, create=False)
    project.close()
    run(project.root, host, port, workers=workers)
