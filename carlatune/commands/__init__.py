"""One module per subcommand; each holds only click glue over the core."""

from __future__ import annotations

import click

from carlatune.commands.bench import bench
from carlatune.commands.placeholders import PLACEHOLDERS
from carlatune.commands.serve import serve

COMMANDS: list[click.Command] = [bench, serve, *PLACEHOLDERS]
