"""The progress line on a (fake) terminal: time elapsed and left, conv only when it ends a
run, log warnings on lines of their own above it."""

from __future__ import annotations

import io
import itertools
import logging
import re
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from carlatune import session
from carlatune.journal import read_journal
from carlatune.progress import CLEAR, Progress, clock_text
from tests.toys import LAG_PROFILE

ERASE = "\033[K"


class Terminal(io.StringIO):
    """A stream that says it is a terminal, as stderr in a console does."""

    def isatty(self) -> bool:
        return True


def ticking(step: float) -> Callable[[], float]:
    """A wall clock that moves ``step`` seconds each time it is read."""
    ticks = itertools.count(0.0, step)
    return lambda: next(ticks)


def dry_run(tmp_path: Path, text: str, progress: Progress, trials: int) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(text)
    plan = session.plan(path, mode=session.DRY_RUN, trials=trials, out=tmp_path / "run")
    try:
        session.execute(plan, progress)
    finally:
        progress.close()


def times(lines: list[str]) -> list[tuple[str, str]]:
    """(elapsed, left) of each drawn line."""
    found = [re.search(r"(\S+) elapsed, (\S+) left", line) for line in lines]
    assert all(found), lines
    return [(m.group(1), m.group(2)) for m in found if m]


def drawn(out: str) -> list[str]:
    """Every state of the progress line, in order (the bar redrawn under a log line too)."""
    lines = []
    for part in re.split(r"\r|\n", out.replace(ERASE, "")):
        if part.startswith("["):
            lines.append(part)
    return lines


Attach = Callable[[Terminal], "logging.StreamHandler[Terminal]"]


@pytest.fixture
def warnings_to() -> Iterator[Attach]:
    """Log warnings to a stream as the command line does (a root stream handler)."""
    handlers: list[logging.StreamHandler[Terminal]] = []

    def attach(stream: Terminal) -> logging.StreamHandler[Terminal]:
        handler = logging.StreamHandler(stream)
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        logging.getLogger().addHandler(handler)
        handlers.append(handler)
        return handler

    # whatever an earlier command of this process set ("carlatune bench peers" quiets it)
    quieted = logging.getLogger("carlatune")
    level = quieted.level
    quieted.setLevel(logging.WARNING)
    yield attach
    quieted.setLevel(level)
    for handler in handlers:
        logging.getLogger().removeHandler(handler)


def test_clock_text() -> None:
    assert [clock_text(s) for s in (0, 9.4, 59.6, 61, 3599, 3600, 3661, 36000)] == [
        "0:00", "0:09", "1:00", "1:01", "59:59", "1:00:00", "1:01:01", "10:00:00"]


def test_drawn_on_a_terminal_only() -> None:
    assert Progress(5, stream=Terminal()).enabled
    assert not Progress(5, stream=io.StringIO()).enabled
    assert not Progress(5, stream=Terminal(), enabled=False).enabled


def test_elapsed_and_left_from_the_mean_trial(tmp_path: Path) -> None:
    term = Terminal()
    # the clock moves 10 s per reading: each trial takes 10 s of wall time
    dry_run(tmp_path, LAG_PROFILE, Progress(4, stream=term, clock=ticking(10.0),
                                           columns=200), trials=4)
    lines = drawn(term.getvalue())
    # baseline, 4 learning trials, verification: 6 trials, 10 s each
    assert [line.split("]")[1].split()[0] for line in lines] == [
        "baseline", "1/4", "2/4", "3/4", "4/4", "verify"]
    assert times(lines) == [("0:10", "0:50"), ("0:20", "0:40"), ("0:30", "0:30"),
                     ("0:40", "0:20"), ("0:50", "0:10"), ("1:00", "0:00")]
    # the learner's convergence ends nothing here (no stop.convergence): not shown
    assert not any("conv" in line for line in lines)
    assert term.getvalue().endswith("\n")


def test_time_left_follows_the_trials_so_far(tmp_path: Path) -> None:
    # trials that take 3 s, then 30 s: the estimate follows the mean so far
    readings = iter([0.0, 3.0, 6.0, 36.0, 66.0, 96.0])
    term = Terminal()
    dry_run(tmp_path, LAG_PROFILE, Progress(3, stream=term, clock=lambda: next(readings),
                                           columns=200), trials=3)
    # means 3, 3, 12, 16.5, 19.2: times 4, 3, 2, 1 and 0 trial(s) left
    assert times(drawn(term.getvalue())) == [("0:03", "0:12"), ("0:06", "0:09"), ("0:36", "0:24"),
                     ("1:06", "0:16"), ("1:36", "0:00")]


def test_conv_is_shown_against_the_stop_rule(tmp_path: Path) -> None:
    term = Terminal()
    text = LAG_PROFILE.replace("stop:\n  trials: 20", "stop:\n  trials: 20\n  convergence: 0.99")
    dry_run(tmp_path, text, Progress(3, stream=term, columns=200), trials=3)
    lines = drawn(term.getvalue())
    assert lines and all(re.search(r" left  conv \d\.\d\d/0\.99  reward ", line) for line in lines)


def test_the_line_fits_the_terminal(tmp_path: Path) -> None:
    term = Terminal()
    dry_run(tmp_path, LAG_PROFILE, Progress(3, stream=term, columns=40), trials=3)
    lines = drawn(term.getvalue())
    assert lines and all(len(line) == 39 for line in lines)
    assert lines[0].startswith("[----------] baseline  0:0")


def test_warnings_go_above_the_line(tmp_path: Path, warnings_to: Attach) -> None:
    # y settles at kp/(1+kp): above 0.6 (kp > 1.5; the baseline is 1) the plant reads NaN
    # and the trial fails
    text = LAG_PROFILE.replace("plant: toy-lag", "plant: toy-lag\n    options: {fail_above: 0.6}"
                               ) + "safety:\n  max_failures: 100\n"
    term = Terminal()
    handler = warnings_to(term)
    dry_run(tmp_path, text, Progress(20, stream=term, columns=200), trials=20)
    failed = [r for r in read_journal(tmp_path / "run" / "journal.jsonl")
              if r.get("kind") == "learn" and r["status"] != "ok"]
    assert failed
    out = term.getvalue()
    records = [line for line in out.split("\n") if "WARNING" in line]
    assert len(records) == len(failed)
    for line in records:
        # the line was erased first, and the record stands alone on its line
        assert line.split(CLEAR)[-1].startswith("WARNING carlatune.tuner: trial ")
        assert CLEAR + "WARNING" in line
    # after each record the line is drawn again, below it
    after = out.split("\n")
    for i, line in enumerate(after[:-1]):
        if "WARNING" in line:
            assert after[i + 1].startswith("[")
    # and once the run is over, the handler writes to the terminal itself again
    assert handler.stream is term
