"""`rovermap demo`: build the synthetic demo site (if needed) and serve it.

A first map in a minute: when the site is not built yet, the map is served as soon as a
preview basemap (rendered at 1 m, ~16x quicker than the full 0.25 m one) and the traverse
are there; the rest is built by a background ``rovermap demo --no-serve`` process while the
page is open: the DEM (a layer below the basemap), the full-resolution basemap (which
replaces the preview as a new build of the same layer: ``layers_version`` on the page's
event stream), then the Navcam mosaics, each showing on the map as it lands
(``mosaics_version``).  The page's status line follows the meta ``demo_progress``.  The
background build stops with the server; the next ``rovermap demo`` carries on where it
stopped.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import click

from .options import handle_errors, is_quiet, main, project_path, say, show_progress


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
@click.option("--wait", is_flag=True,
              help="Build everything (the Navcam mosaics too) before serving.")
@click.option("--no-preview", is_flag=True, hidden=True,
              help="Serve once the full basemap is built (no preview first; benchmarks).")
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to serve on.")
@click.option("--port", type=click.IntRange(1, 65535), default=8000, show_default=True,
              help="Port to serve on.")
@click.pass_context
@handle_errors
def demo(ctx: click.Context, size: int, seed: int, long_: bool, dense: bool, rebuild: bool,
         no_navcam: bool, no_serve: bool, wait: bool, no_preview: bool, host: str,
         port: int) -> None:
    """Build a synthetic but realistic Mars site into the project folder, then serve it.

    The site (terrain, HiRISE-like basemap, DEM, named features, a rover traverse with
    dead-reckoning drift, Navcam mosaics) derives from --size, --seed, --long and --dense;
    it is rebuilt only when those change (or with --rebuild).  Unless --no-serve or --wait,
    the map is served once a preview basemap and the traverse are built, and the DEM, the
    full-resolution basemap and the Navcam mosaics are added in the background while it is
    open.
    """
    from ..demo.site import build_demo

    root = project_path(ctx)
    later = not (no_serve or wait)
    t = time.perf_counter()
    project = build_demo(root, size=size, seed=seed, long=long_, dense=dense,
                         progress=show_progress(ctx), rebuild=rebuild,
                         navcam=not (later or no_navcam), preview=later and not no_preview)
    meta = project.get_meta("demo") or {}
    st = meta.get("traverse", {})
    steps = meta.get("steps", {})
    pending = later and not (steps.get("pyramid") and (no_navcam or steps.get("navcam")))
    say(
        f"rovermap: demo site ready in {root} ({time.perf_counter() - t:.1f} s): "
        f"{st.get('points', '?')} traverse points, {st.get('navcam', '?')} Navcam locations, "
        f"reported-vs-true error RMS {st.get('rms_m', '?')} m, max {st.get('max_m', '?')} m"
        + ("; the full basemap and the Navcam mosaics are being added while the map is open"
           if pending else ""))
    project.close()
    if no_serve:
        return
    try:
        from ..server import serve
    except ImportError:
        click.echo("rovermap: the server (rovermap.server) is not available; built only",
                   err=True)
        return
    args = ["--size", str(size), "--seed", str(seed), *(["--long"] if long_ else []),
            *(["--dense"] if dense else []), *(["--no-navcam"] if no_navcam else [])]
    with _background_build(root, args, quiet=is_quiet(ctx)) if pending \
            else contextlib.nullcontext():
        serve(root, host, port)


def _stopped(root: Path) -> None:
    """Say in ``demo_progress`` that the background build stopped (the page hides its line)."""
    from ..demo.site import PROGRESS_KEY
    from ..project import Project

    with contextlib.suppress(Exception):
        p = Project(root)
        try:
            p.set_meta(PROGRESS_KEY, {"stage": "stopped", "text": "the demo build stopped; "
                                      "`rovermap demo` carries on", "done": 0, "total": 0,
                                      "updated": round(time.time(), 1)})
        finally:
            p.close()


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _die_with_parent() -> None:
    """In the child: SIGTERM when the server process dies, however it dies (Linux; uvicorn
    ends a SIGTERM'd server by re-raising the signal, which skips ``finally`` blocks)."""
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG


@contextlib.contextmanager
def _background_build(root: Path, args: list[str], *,
                      quiet: bool) -> Iterator[subprocess.Popen[bytes]]:
    """``rovermap demo --no-serve`` (the rest of the build) in a child process while serving,
    stopped with its workers (SIGTERM to its process group) when the server stops; its files
    are written atomically, so nothing half-written is left."""
    cmd = [sys.executable, "-m", "rovermap", "--data", str(root), "-q", "demo", "--no-serve",
           *args]
    # Its own process group, so that stopping it stops its worker processes too.
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, start_new_session=True,
                            preexec_fn=_die_with_parent)
    # uvicorn ends a SIGTERM'd server by re-raising SIGTERM under the handler it found: make
    # that an exception here, so the ``finally`` below runs.
    old = signal.signal(signal.SIGTERM, _interrupt)
    try:
        yield proc
    finally:
        signal.signal(signal.SIGTERM, old)
        stopped = proc.poll() is None
        if stopped:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(30)
            # Pool workers that took the SIGTERM as an interrupt (and removed their temporary
            # files) wait on their dead pool's queue for ever: end the rest of the group.
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            _stopped(root)
        elif proc.returncode != 0 and not quiet:
            click.echo(f"rovermap: the background Navcam build failed (exit {proc.returncode});"
                       " run `rovermap demo --no-serve` to see why", err=True)
