"""`rovermap demo`: build the synthetic demo site (if needed) and serve it."""

from __future__ import annotations

import time

import click

from .options import handle_errors, main, project_path


@main.command()
@click.option("--size", type=click.IntRange(256, 1 << 18), default=8192, show_default=True,
              help="Basemap side in pixels (0.25 m each; 8192 = a 2048 m square site).")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed of the site.")
@click.option("--long", "long_", is_flag=True,
              help="An Opportunity-scale traverse: 50,000+ points, 800+ Navcam locations.")
@click.option("--dense", is_flag=True,
              help="Add 300+ Navcam locations on a 200 x 200 m crater wall (partial mosaics).")
@click.option("--rebuild", is_flag=True, help="Rebuild from scratch even if already built.")
@click.option("--no-navcam", is_flag=True, help="Leave out the Navcam mosaics (faster).")
@click.option("--no-serve", is_flag=True, help="Only build; do not start the server.")
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to serve on.")
@click.option("--port", type=click.IntRange(1, 65535), default=8000, show_default=True,
              help="Port to serve on.")
@click.pass_context
@handle_errors
def demo(ctx: click.Context, size: int, seed: int, long_: bool, dense: bool, rebuild: bool,
         no_navcam: bool, no_serve: bool, host: str, port: int) -> None:
    """Build a synthetic but realistic Mars site into the project folder, then serve it.

    The site (terrain, HiRISE-like basemap, DEM, named features, a rover traverse with
    dead-reckoning drift, Navcam mosaics) derives from --size, --seed, --long and --dense;
    it is rebuilt only when those change (or with --rebuild).
    """
    from ..demo.site import build_demo

    root = project_path(ctx)
    t = time.perf_counter()
    project = build_demo(root, size=size, seed=seed, long=long_, dense=dense,
                         progress=True, rebuild=rebuild, navcam=not no_navcam)
    meta = project.get_meta("demo") or {}
    st = meta.get("traverse", {})
    click.echo(
        f"rovermap: demo site ready in {root} ({time.perf_counter() - t:.1f} s): "
        f"{st.get('points', '?')} traverse points, {st.get('navcam', '?')} Navcam locations, "
        f"reported-vs-true error RMS {st.get('rms_m', '?')} m, max {st.get('max_m', '?')} m")
    if no_serve:
        return
    try:
        from ..server import serve
    except ImportError:
        click.echo("rovermap: the server (rovermap.server) is not available; built only",
                   err=True)
        return
    serve(root, host, port)
