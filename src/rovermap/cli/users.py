"""`rovermap users`: the accounts of a team server (names, roles, passwords, API tokens)."""

from __future__ import annotations

import json
import sys

import click

from ..db import accounts
from .options import handle_errors, main, open_project


def _password(confirm: bool = True) -> str:
    """The password: prompted (twice) on a terminal, else the first line of stdin."""
    if sys.stdin.isatty():
        return str(click.prompt("Password", hide_input=True, confirmation_prompt=confirm))
    line = sys.stdin.readline()
    return line.rstrip("\r\n")


@main.group()
def users() -> None:
    """Accounts: who may read (viewer), correct (editor) or also restore and manage (admin).

    With at least one account the server asks everyone to log in, and may listen beyond this
    machine (`rovermap serve --host 0.0.0.0`).
    """


@users.command("add")
@click.argument("name")
@click.option("--role", type=click.Choice(accounts.ROLES), default="editor", show_default=True)
@click.pass_context
@handle_errors
def add(ctx: click.Context, name: str, role: str) -> None:
    """Create the account NAME (password from the terminal, or stdin when piped)."""
    acct = accounts.add_user(open_project(ctx, create=False), name, role, _password())
    click.echo(f"added {acct.name} ({acct.role})")


@users.command("list")
@click.option("--json", "as_json", is_flag=True, help="One JSON array (name, role, created).")
@click.pass_context
@handle_errors
def list_(ctx: click.Context, as_json: bool) -> None:
    """List the accounts."""
    rows = accounts.users(open_project(ctx, create=False))
    if as_json:
        click.echo(json.dumps(rows))
        return
    if not rows:
        click.echo("no accounts (the server runs for this machine only, as you)")
    for r in rows:
        click.echo(f"{r['name']:<24} {r['role']:<7} {r['created']}")


@users.command("remove")
@click.argument("name")
@click.pass_context
@handle_errors
def remove(ctx: click.Context, name: str) -> None:
    """Delete the account NAME, its sessions and tokens (its events keep its name)."""
    accounts.remove_user(open_project(ctx, create=False), name)
    click.echo(f"removed {name}")


@users.command("passwd")
@click.argument("name")
@click.pass_context
@handle_errors
def passwd(ctx: click.Context, name: str) -> None:
    """Set a new password for NAME (its open sessions end)."""
    accounts.set_password(open_project(ctx, create=False), name, _password())
    click.echo(f"password of {name} changed")


@users.command("token")
@click.argument("name")
@click.pass_context
@handle_errors
def token(ctx: click.Context, name: str) -> None:
    """Print a new API token for NAME (send it as `Authorization: Bearer TOKEN`).

    The token is shown once; only its hash is stored.
    """
    click.echo(accounts.new_token(open_project(ctx, create=False), name))
