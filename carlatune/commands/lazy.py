"""A click group whose subcommands are imported only when one is run or its help shown.

The group lists its subcommands (``--help``) from a registry of names, import paths and
one-line helps, so listing them imports none: ``carlatune --help`` and a refused argument
stay as quick as Python's own start-up, and numpy, scipy, the learners and the field-bus
libraries load only for the command that needs them.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

import click

#: name -> ("module" or "module:attribute" (default attribute: ``command``), one-line help)
Registry = Mapping[str, tuple[str, str]]


class LazyGroup(click.Group):
    def __init__(self, *args: Any, lazy: Registry | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.lazy: dict[str, tuple[str, str]] = dict(lazy or {})

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*self.commands, *self.lazy})

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in self.commands and name in self.lazy:
            self.add_command(self.load(name), name)
        return self.commands.get(name)

    def load(self, name: str) -> click.Command:
        """Import the command registered as ``name``."""
        target = self.lazy[name][0]
        module, _, attribute = target.partition(":")
        command = getattr(importlib.import_module(module), attribute or "command")
        if not isinstance(command, click.Command):
            raise TypeError(f"{target} is not a click command")
        return command

    def listed_help(self, name: str, limit: int) -> str:
        """The listed help of ``name``: the registry's line, cut to ``limit`` as click
        cuts a command's own."""
        if name in self.lazy:
            return click.Command(name, help=self.lazy[name][1]).get_short_help_str(limit)
        return self.commands[name].get_short_help_str(limit)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        names = [n for n in self.list_commands(ctx)
                 if n in self.lazy or not self.commands[n].hidden]
        if not names:
            return
        limit = formatter.width - 6 - max(len(n) for n in names)
        with formatter.section("Commands"):
            formatter.write_dl([(n, self.listed_help(n, limit)) for n in names])
