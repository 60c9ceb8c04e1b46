"""A live progress line for long runs: trial, time elapsed and left, reward, best so far.

Drawn on a terminal only (as pip and black do): when stderr is not a terminal, or with
``--quiet``, nothing is printed until the final summary. While the line is drawn, log
records written to the same stream (the command line's warnings) go on lines of their own
above it: the line is cleared, the record written, the line drawn again.

The time left is the mean wall time of the trials drawn so far (from the start of the
progress, so the first includes opening the driver and reading what the machine holds)
times the trials left: the learning trials not run yet, and the verification trial if the
profile asks for one (an upper bound when ``stop.convergence`` may end the run sooner). The
learner's convergence is shown only when the profile stops on it
(``stop.convergence``), as ``conv 0.42/0.95``: without that rule it ends nothing, and
its measure (eq 5.23 on the least concentrated parameter, clipped at 0) reads 0.00 for as
long as any parameter's policy is no narrower than uniform, which with several parameters
or a policy with two modes can be most of a run (docs/algorithms.md); the gains file and
the report give its final value.
"""

from __future__ import annotations

import logging
import shutil
import sys
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TextIO

from carlatune.journal import Kind, TrialRecord

if TYPE_CHECKING:
    from carlatune.tuner import Tuner

CLEAR = "\r\033[K"  # back to the line's start, erase to its end


def clock_text(seconds: float) -> str:
    """``M:SS`` below an hour, ``H:MM:SS`` from one."""
    whole = max(0, round(seconds))
    hours, rest = divmod(whole, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


class Progress:
    WIDTH = 10

    def __init__(self, total: int, *, stream: TextIO | None = None,
                 enabled: bool | None = None, clock: Callable[[], float] = time.monotonic,
                 columns: int | None = None) -> None:
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        #: the wall clock of elapsed and left (injectable, as the tuner's)
        self.clock = clock
        self.started = clock()
        #: the terminal's width (None: asked at each draw); the line is cut to fit it,
        #: since a line that wraps cannot be redrawn in place
        self.columns = columns
        self.shown = 0
        self._bar: str | None = None
        self._drawn = False
        self._lock = threading.Lock()
        self._capturing = False
        self._captured: list[tuple[logging.StreamHandler[Any], Any]] = []

    def trials_left(self, rec: TrialRecord, tuner: Tuner) -> int:
        if rec.kind == Kind.VERIFY:
            return 0
        verify = 1 if tuner.profile.stop.verify else 0
        return max(self.total - tuner.learned, 0) + verify

    def line(self, rec: TrialRecord, tuner: Tuner) -> str:
        done = tuner.learned
        filled = int(self.WIDTH * done / max(self.total, 1))
        bar = "#" * filled + "-" * (self.WIDTH - filled)
        label = rec.kind.value if rec.kind != Kind.LEARN else f"{done}/{self.total}"
        wide = max(len("baseline"), 2 * len(str(self.total)) + 1)
        elapsed = self.clock() - self.started
        left = elapsed / max(self.shown, 1) * self.trials_left(rec, tuner)
        stop = tuner.profile.stop.convergence
        conv = "" if stop is None else f"  conv {tuner.learner.convergence():4.2f}/{stop:g}"
        reward = rec.measured_reward
        shown = f"{reward:8.4g}" if reward is not None else f"{rec.status.value:>8}"
        best = f"{tuner.best_seen:8.4g}" if tuner.best_seen is not None else ""
        # how far, then how good: on a narrow terminal the end is cut
        return (f"[{bar}] {label:>{wide}}  {clock_text(elapsed)} elapsed, "
                f"{clock_text(left)} left{conv}  reward {shown}  best {best}").rstrip()

    def __call__(self, rec: TrialRecord, tuner: Tuner) -> None:
        if not self.enabled:
            return
        self.shown += 1
        columns = self.columns or shutil.get_terminal_size().columns
        bar = self.line(rec, tuner)[:max(columns - 1, 1)]
        if not self._capturing:
            self._capture_logs()
        with self._lock:
            self._bar = bar
            self.stream.write("\r" + bar + "\033[K")
            self.stream.flush()
            self._drawn = True

    def write_above(self, text: str) -> None:
        """Write ``text`` (whole lines) on the stream with the progress line kept below it."""
        with self._lock:
            if self._drawn:
                self.stream.write(CLEAR)
                self._drawn = False
            self.stream.write(text)
            if text.endswith("\n") and self._bar is not None:
                self.stream.write(self._bar + "\033[K")
                self._drawn = True
            self.stream.flush()

    def _capture_logs(self) -> None:
        """Route the root logger's handlers that write to this stream through
        :meth:`write_above` until :meth:`close`. (Outside the line's lock: a handler
        takes its own lock to write, then the line's.)"""
        self._capturing = True
        for handler in logging.getLogger().handlers:
            if isinstance(handler, logging.StreamHandler) and handler.stream is self.stream:
                old = handler.setStream(_AboveTheBar(self))
                if old is not None:
                    self._captured.append((handler, old))

    def close(self) -> None:
        for handler, stream in self._captured:
            handler.setStream(stream)
        self._captured.clear()
        self._capturing = False
        with self._lock:
            if self._drawn:
                self.stream.write("\n")
                self.stream.flush()
                self._drawn = False


class _AboveTheBar:
    """The stream a captured log handler writes to: each record above the progress line."""

    def __init__(self, progress: Progress) -> None:
        self.progress = progress

    def write(self, text: str) -> int:
        self.progress.write_above(text)
        return len(text)

    def flush(self) -> None:
        pass
