"""The command line: a thin click layer over the core (as black's ``main`` over its library).

Click parses; each command module in :mod:`carlatune.commands` (imported when its command
runs, by :class:`~carlatune.commands.lazy.LazyGroup`) calls into the core with
plain values; errors become one line on stderr and an exit code here, at one boundary
(codes in :mod:`carlatune.errors`). ``--debug`` shows the traceback as well.
"""

from __future__ import annotations

import logging
import os
import sys
import traceback
from typing import Any

import click

from carlatune import __version__
from carlatune.commands import COMMANDS
from carlatune.commands.lazy import LazyGroup
from carlatune.errors import EXIT_INTERRUPTED, EXIT_PIPE_CLOSED, CarlatuneError, UsageError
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
        except BrokenPipeError:
            # the reader went away (`carlatune profiles list | head`): nobody to tell, and
            # the interpreter's own flush at exit must not fail on the closed pipe either
            _discard_stdout()
            ctx.exit(EXIT_PIPE_CLOSED)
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


def _discard_stdout() -> None:
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real file descriptor (click's test runner)
        pass
    finally:
        os.close(devnull)


@click.group(cls=Boundary, lazy=COMMANDS, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="carlatune")
@click.option("--debug", is_flag=True, help="Show tracebacks and debug logging.")
@click.pass_context
def main(ctx: click.Context, debug: bool) -> None:
    """Tune PID gains and set-points online with learning automata (CARLA, ESCARLA).

    \b
    Exit codes: 0 ok, 1 internal error, 2 bad input,
    4 driver/communication error, 5 safety stop (or values not put back),
    6 locked (the run directory, or the machine by another run), 130 interrupted
    (values put back), 141 output closed.
    """
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug
    logging.basicConfig(level=logging.DEBUG if debug else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    # pymodbus logs every retry at WARNING; its errors reach the user as DriverError lines.
    logging.getLogger("pymodbus").setLevel(logging.DEBUG if debug else logging.CRITICAL)

