"""Terminating signals during a run: each one unwinds the run so that the values from before
the run are put back, and none cuts that restore short.

SIGINT (Ctrl-C), SIGTERM (a supervisor, ``kill``), SIGHUP (a dropped SSH session, a closed
terminal) and SIGQUIT (Ctrl-\\) would otherwise end the process where it stands, SIGHUP and
SIGQUIT without unwinding at all, and leave the machine on a trial's values with its start
edge high. Inside :func:`interrupting` (the CLI wraps a run in it) the first of them raises
:class:`Interrupted` wherever the run is, so the loop's way out, the restore, runs; any
further one while the run stops is acknowledged on stderr and ignored. A machine left on
untested values is worse than a process that takes a few seconds more to end; ``kill -9``
still ends it at once (docs/safety.md).

:func:`shielded` marks the restore itself. Outside :func:`interrupting` (the tuner used as
a library, in the main thread) it holds the four signals back for its block and delivers
them when it ends, to whatever handled them before.

This module is core: no click. It writes its acknowledgements to stderr's file descriptor
itself, which is safe from a signal handler and survives a closed terminal.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import FrameType
from typing import Any

#: the signals that ask a process to end and that a process can catch
TERMINATING: tuple[str, ...] = ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")


class Interrupted(KeyboardInterrupt):
    """A terminating signal unwinding the run. Once the restore on the way out has run,
    ``put_back`` says what it put back, for the command's last line."""

    def __init__(self, signal_name: str = "SIGINT", put_back: str | None = None) -> None:
        super().__init__(signal_name)
        self.signal_name = signal_name
        self.put_back = put_back


def interrupted_line(err: KeyboardInterrupt) -> str:
    """The last line of an interrupted command: which signal, and what the restore put
    back when one ran."""
    if not isinstance(err, Interrupted):
        return "interrupted"
    text = f"interrupted by {err.signal_name}"
    if err.put_back is not None:
        text += f"; values from before the run put back: {err.put_back}"
    return text


@dataclass
class _State:
    #: the handlers of :func:`interrupting` are installed
    active: bool = False
    #: the signal that started the way out (None: none yet)
    stopping: str | None = None
    #: what the open :func:`shielded` blocks protect, innermost last
    shields: list[str] = field(default_factory=list)
    #: signals held back by a :func:`shielded` block outside :func:`interrupting`
    held: list[int] = field(default_factory=list)


_state = _State()


def _say(text: str) -> None:
    with contextlib.suppress(OSError):  # a closed terminal (SIGHUP) or pipe: nobody to tell
        os.write(2, (text + "\n").encode())


def _name(signum: int) -> str:
    return signal.Signals(signum).name


def _catchable() -> list[int]:
    # SIGHUP and SIGQUIT do not exist everywhere
    return [int(getattr(signal, n)) for n in TERMINATING if hasattr(signal, n)]


def _install(handler: Any) -> dict[int, Any]:
    previous: dict[int, Any] = {}
    for signum in _catchable():
        before = signal.signal(signum, handler)
        # None: a handler not installed from Python; the default is the closest to it
        previous[signum] = before if before is not None else signal.SIG_DFL
    return previous


def _uninstall(previous: dict[int, Any]) -> None:
    for signum, handler in previous.items():
        signal.signal(signum, handler)


def _on_signal(signum: int, frame: FrameType | None) -> None:
    name = _name(signum)
    if _state.shields:
        what = _state.shields[-1]
        _say(f"carlatune: {name} during {what}: finishing {what} first")
        return
    if _state.stopping is not None:
        _say(f"carlatune: {name} while stopping on {_state.stopping}: ignored; the values "
             "from before the run are put back first")
        return
    _state.stopping = name
    raise Interrupted(name)


@contextmanager
def interrupting() -> Iterator[None]:
    """For the block, every terminating signal unwinds as :class:`Interrupted` (the first)
    or is acknowledged and ignored (any later one). Only in the main thread, where Python
    runs signal handlers; elsewhere the block runs unchanged."""
    if threading.current_thread() is not threading.main_thread() or _state.active:
        yield
        return
    previous = _install(_on_signal)
    _state.active, _state.stopping = True, None
    try:
        yield
    finally:
        _uninstall(previous)
        _state.active, _state.stopping = False, None


def _hold(signum: int, frame: FrameType | None) -> None:
    what = _state.shields[-1] if _state.shields else "the restore"
    _say(f"carlatune: {_name(signum)} during {what}: finishing {what} first")
    _state.held.append(signum)


@contextmanager
def shielded(what: str = "the restore") -> Iterator[None]:
    """No terminating signal interrupts the block. Inside :func:`interrupting` a signal is
    acknowledged and ignored (the run is already on its way out, or ends right after);
    outside it, in the main thread, it is held back and delivered when the block ends."""
    own: dict[int, Any] | None = None
    if not _state.active and not _state.shields and \
            threading.current_thread() is threading.main_thread():
        own = _install(_hold)
    _state.shields.append(what)
    try:
        yield
    finally:
        _state.shields.pop()
        if own is not None:
            _uninstall(own)
            held, _state.held = _state.held, []
            for signum in dict.fromkeys(held):
                signal.raise_signal(signum)
