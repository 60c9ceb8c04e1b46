"""The exception tree of carlatune and the exit code each branch ends a command with.

::

    CarlatuneError                 exit 1  (anything not listed below)
     +-- UsageError                exit 2  bad input: profile, option, file, run directory
     |    +-- ProfileError         exit 2  a profile that does not load or validate
     +-- DriverError               exit 4  the medium failed: connection, timeout, protocol
     |    +-- LinkError            exit 4  the link failed: connection refused or lost, bus
     |         |                           error (an outage, which may pass)
     |         +-- DriverTimeout   exit 4  no answer within the configured timeout
     +-- SafetyStop                exit 5  an envelope, watchdog or limit ended the run, or
     |                                     the values from before the run were not put back
     +-- RunLocked                 exit 6  another process holds the run directory
     +-- MachineLocked             exit 6  another process works on the same machine

    SIGINT (Ctrl-C), SIGTERM,      exit 130 once the values from before the run are put
    SIGHUP, SIGQUIT                         back (5 if they could not be)

The CLI turns these into one line on stderr at a single boundary (``carlatune.cli``);
``--debug`` shows the traceback as well. The core raises them and never calls ``sys.exit``.
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_INTERRUPTED = 130
#: the reader of the output went away (``carlatune profiles list | head``): 128 + SIGPIPE
EXIT_PIPE_CLOSED = 141


class CarlatuneError(Exception):
    """Base of every error carlatune raises on purpose."""

    exit_code = 1


class UsageError(CarlatuneError, ValueError):
    """Bad input from the user: an option, a file, a run directory."""

    exit_code = 2


#: what str.splitlines splits on: none of it may reach a one-line message
_LINE_BREAKS = frozenset("\n\r\v\f\x1c\x1d\x1e\x85\u2028\u2029")


class ProfileError(UsageError):
    """A profile that does not load or validate. The message names the file, line and key."""

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None,
                 key: str | None = None) -> None:
        self.path = path
        self.line = line
        self.key = key
        where = ""
        if path is not None:
            where = path + (f":{line}" if line is not None else "") + ": "
        what = f"{key}: " if key else ""
        # one line, whatever a file's keys and values hold (a quoted "a\nb" key)
        text = f"{where}{what}{message}"
        super().__init__("".join(repr(c)[1:-1] if c in _LINE_BREAKS else c for c in text)
                         if any(c in _LINE_BREAKS for c in text) else text)


class DriverError(CarlatuneError):
    """The medium failed. The message names the register, frame or signal involved."""

    exit_code = 4


class LinkError(DriverError):
    """The link to the machine failed, not a request on it: a connection refused or lost, a
    bus error. Unlike a refused value or an undecodable frame this is an outage, which may
    pass: the loop waits before the next trial and the restore keeps trying."""


class DriverTimeout(LinkError):
    """No answer within the configured timeout and retries."""


def is_link_failure(err: BaseException) -> bool:
    """Whether ``err``, or an error it was raised from, is a :class:`LinkError` (a set that
    failed part-way wraps the driver's error)."""
    seen: BaseException | None = err
    while seen is not None:
        if isinstance(seen, LinkError):
            return True
        seen = seen.__cause__
    return False


class SafetyStop(CarlatuneError):
    """A safety envelope, watchdog or limit ended the run."""

    exit_code = 5


class RunLocked(CarlatuneError):
    """Another process holds the lock on the run directory."""

    exit_code = 6


class MachineLocked(CarlatuneError):
    """Another process holds the lock on the machine (carlatune.machinelock): it is being
    tuned, resumed or applied to from this host."""

    exit_code = 6


EXIT_CODES: dict[str, int] = {
    "ok": EXIT_OK,
    "error": CarlatuneError.exit_code,
    "bad input": UsageError.exit_code,
    "driver": DriverError.exit_code,
    "safety stop": SafetyStop.exit_code,
    "run locked": RunLocked.exit_code,
    "machine locked": MachineLocked.exit_code,
    "interrupted": EXIT_INTERRUPTED,
    "output closed": EXIT_PIPE_CLOSED,
}
