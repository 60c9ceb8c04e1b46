"""Benchmarks run thousands of dry runs, whose failed trials each log a warning: the
benchmark's data, not news to its reader."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator


@contextlib.contextmanager
def quiet_runs() -> Iterator[None]:
    """carlatune's own warnings held back for the block, the level put back after it (for
    whatever runs in this process next: a test's log capture, another command)."""
    log = logging.getLogger("carlatune")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        log.setLevel(level)
