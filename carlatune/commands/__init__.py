"""One module per subcommand; each holds only click glue over the core."""

from __future__ import annotations

import click

from carlatune.commands.bench import bench
from carlatune.commands.export import export_command
from carlatune.commands.profiles import profiles
from carlatune.commands.report import report_command
from carlatune.commands.serve import serve
from carlatune.commands.tune import dry_run, resume, run

COMMANDS: list[click.Command] = [dry_run, run, resume, export_command, report_command,
                                 profiles, serve, bench]
