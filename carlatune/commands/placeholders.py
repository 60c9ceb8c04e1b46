"""Commands that are part of the interface but not built yet: each says so and exits 3.

A command moves out of this list into a module of its own when it is built.
"""

from __future__ import annotations

import click

from carlatune.errors import NotBuiltError

_PENDING = {
    "serve": "Serve a simulated machine over Modbus or CAN.",
}


def _placeholder(name: str, help_text: str) -> click.Command:
    @click.command(name, help=f"{help_text} [not built yet]",
                   context_settings={"ignore_unknown_options": True})
    @click.argument("args", nargs=-1, type=click.UNPROCESSED)
    def command(args: tuple[str, ...]) -> None:
        raise NotBuiltError(f"'carlatune {name}' is not built yet")

    return command


PLACEHOLDERS: list[click.Command] = [_placeholder(n, h) for n, h in _PENDING.items()]
