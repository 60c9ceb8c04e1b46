"""The append-only journal of a run: one JSON object per line, one line per trial.

A line is written whole, flushed and fsynced before the learner hears of the trial, so a
completed trial is never lost. A crash in the middle of a write leaves a torn last line:
:func:`read_journal` detects it, drops it (truncating the file) and warns, and the run
repeats that trial, which was not completed.
"""

from __future__ import annotations

import json
import logging
import math
import os
from pathlib import Path
from typing import Any

from carlatune.errors import UsageError

log = logging.getLogger("carlatune.journal")


def _clean(value: Any) -> Any:
    """JSON has no inf or NaN: store them as strings that read back as floats."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def append(path: Path, record: dict[str, Any], *, durable: bool = True) -> None:
    """Append one whole line; ``durable`` fsyncs it before returning (the journal's lines
    must be; a report's statistics need not)."""
    line = json.dumps(_clean(record), sort_keys=True, allow_nan=False) + "\n"
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(line)
        fh.flush()
        if durable:
            os.fsync(fh.fileno())


def read_journal(path: Path, *, repair: bool = False, warn: bool = True
                 ) -> list[dict[str, Any]]:
    """All whole records. A torn last line is dropped with a warning (unless ``warn`` is
    False, for a look ahead of the read that repairs it) and cut from the file when
    ``repair``; a bad line elsewhere means the file was edited: an error."""
    if not path.exists():
        return []
    raw = path.read_bytes()
    records: list[dict[str, Any]] = []
    good_bytes = 0
    lines = raw.split(b"\n")
    for i, line in enumerate(lines):
        last = i == len(lines) - 1
        if not line:
            if not last:
                good_bytes += 1
            continue
        try:
            rec = json.loads(line)
            if not isinstance(rec, dict):
                raise ValueError("not an object")
            if last:  # a whole record always ends with a newline
                raise ValueError("no final newline")
        except ValueError as err:
            if last:
                if warn:
                        log.warning("%s: dropping a torn last line (%d bytes): %s", path,
                                len(line), err)
                if repair:
                    with open(path, "r+b") as fh:
                        fh.truncate(good_bytes)
                        fh.flush()
                        os.fsync(fh.fileno())
                break
            raise UsageError(f"{path}:{i + 1}: corrupt journal line: {err}") from err
        records.append(rec)
        good_bytes += len(line) + 1
    return records
