"""``carlatune bench NAME``: runs one benchmark module from :data:`carlatune.bench.BENCHES`."""

from __future__ import annotations

import click

from carlatune.bench import BENCHES
from carlatune.commands.lazy import LazyGroup
from carlatune.errors import UsageError
from carlatune.names import suggest


class BenchGroup(LazyGroup):
    """Subcommands imported lazily, so one benchmark's heavy imports never slow another."""

    def resolve_command(self, ctx: click.Context,
                        args: list[str]) -> tuple[str | None, click.Command | None, list[str]]:
        if args and args[0] not in BENCHES and not args[0].startswith("-"):
            raise UsageError(f"unknown benchmark {args[0]!r}{suggest(args[0], BENCHES)}; "
                             f"known: {', '.join(sorted(BENCHES))}")
        return super().resolve_command(ctx, args)


@click.group("bench", cls=BenchGroup, lazy=BENCHES)
def bench() -> None:
    """Benchmarks that print tables of measured numbers (seeds fixed)."""
