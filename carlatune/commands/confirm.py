"""The operator's confirmation before the first write, the one prompt of ``run``,
``resume`` and ``apply``."""

from __future__ import annotations

import sys

import click

from carlatune.errors import UsageError


def confirm_write(question: str) -> None:
    """Ask ``question`` on the terminal; return on yes. Without a terminal: refused (exit
    2). Declined: nothing written (exit 0). Ctrl-C or end of input at the prompt: an
    interrupt (exit 130), with nothing written either."""
    if not sys.stdin.isatty():
        raise UsageError("refusing to write to a machine without confirmation: "
                         "run in a terminal or pass --yes")
    try:
        go = click.confirm(question, default=False, err=True)
    except click.Abort:  # Ctrl-C or end of input at the prompt: end its line first
        click.echo(err=True)
        raise KeyboardInterrupt from None
    if not go:
        click.echo("carlatune: declined: nothing written", err=True)
        raise click.exceptions.Exit(0)
