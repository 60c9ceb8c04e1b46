"""The command line: a thin click layer over the core (as black's ``main`` over its library).

Click parses; each command module in :mod:`carlatune.commands` (imported when its command
runs, by :class:`~carlatune.commands.lazy.LazyGroup`) calls into the core with
plain values; errors become one line on stderr and an exit code here, at one boundary
(codes in :mod:`carlatune.errors`). ``--debug`` shows the traceback as well.
"""

from __future__ import annotations

import logging
import sys
import traceback
from typing import Any

import click

from carlatune import __version__
from carlatune.commands import COMMANDS
from carlatune.commands.lazy import LazyGroup
from carlatune.errors import EXIT_INTERRUPTED, CarlatuneError, UsageError
from carlatune.signals import interrupted_line


class Boundary(LazyGroup):
    """A click group that turns carlatune's errors into one line and a documented exit code."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except CarlatuneError as err:
            if ctx.obj and ctx.obj.get("debug"):
                traceback.print_exc()
            click.echo(f"carlatune: error: {err}", err=True)
            ctx.exit(err.exit_code)
        except KeyboardInterrupt as err:
            # any terminating signal during a run (carlatune.signals); the line says what
            # the restore on the way out put back
            click.echo(f"carlatune: {interrupted_line(err)}", err=True)
            ctx.exit(EXIT_INTERRUPTED)
        except (click.exceptions.Exit, click.Abort, click.ClickException):
            raise
        except OSError as err:
            # a full disk, a permission, a vanished file: the user's to fix, so say which
            if ctx.obj and ctx.obj.get("debug"):
                traceback.print_exc()
            click.echo(f"carlatune: error: {err}", err=True)
            ctx.exit(UsageError.exit_code)
        except Exception as err:
            if ctx.obj and ctx.obj.get("debug"):
                traceback.print_exc()
            click.echo(f"carlatune: internal error: {type(err).__name__}: {err} "
                       "(carlatune --debug ... shows the traceback; please report it)",
                       err=True)
            ctx.exit(CarlatuneError.exit_code)


@click.group(cls=Boundary, lazy=COMMANDS, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="carlatune")
@click.option("--debug", is_flag=True, help="Show tracebacks and debug logging.")
@click.pass_context
def main(ctx: click.Context, debug: bool) -> None:
    """Tune PID gains and set-points online with learning automata (CARLA, ESCARLA).

    \b
    Exit codes: 0 ok, 1 internal error, 2 bad input,
    4 driver/communication error, 5 safety stop (or values not put back),
    6 run directory locked, 130 interrupted (values put back).
    """
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug
    logging.basicConfig(level=logging.DEBUG if debug else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    # pymodbus logs every retry at WARNING; its errors reach the user as DriverError lines.
    logging.getLogger("pymodbus").setLevel(logging.DEBUG if debug else logging.CRITICAL)

