"""`rovermap check [--repair]`: what killed builds left in the project, and its repair.

Opening a project repairs it already (:func:`rovermap.build.recover`); ``check`` opens it
without that, lists each leftover (temporaries of dead processes, builds renamed into place
but never registered, superseded builds, tiles of unlisted layers) and with ``--repair``
removes or adopts them.  Exit status 1 when something is left to repair (no ``--repair``).
"""

from __future__ import annotations

import sys

import click

from ..build import recover
from ..errors import NotFoundError
from ..project import DB_NAME, Project
from .options import emit_json, handle_errors, json_option, main, project_path, say


@main.command()
@click.option("--repair", is_flag=True, help="Remove or adopt what is found.")
@json_option
@click.pass_context
@handle_errors
def check(ctx: click.Context, repair: bool, as_json: bool) -> None:
    """Report (and with --repair fix) what interrupted builds left in the project."""
    root = project_path(ctx)
    if not (root / DB_NAME).exists():
        raise NotFoundError(f"{root}: no rovermap project here (pass --data)")
    project = Project(root, create=False, recover=False)
    found = recover(project, repair=repair)
    if as_json:
        emit_json([{"path": str(f.path), "what": f.what, "action": f.action, "done": f.done}
                   for f in found])
    else:
        for f in found:
            click.echo(str(f))
        say(f"check: {len(found)} leftover(s)" + (", repaired" if repair and found else "")
            + ("" if found else ", the project is clean"), ctx)
    if found and not repair:
        sys.exit(1)
