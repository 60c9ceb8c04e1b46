"""The append-only journal of a run: one JSON object per line, one line per trial.

A line is written whole, flushed and fsynced before the learner hears of the trial, so a
completed trial is never lost. A crash in the middle of a write leaves a torn last line:
:func:`read_journal` detects it, drops it (truncating the file) and warns, and the run
repeats that trial, which was not completed. Any other damage is an error naming the
file and line: a line that is not JSON, and, in a run's journal
(:func:`read_run_journal`), a line deleted, repeated or moved.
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

#: the kinds of a run journal's lines (carlatune.tuner writes them): what the machine held
#: before the first write, the three kinds of trial, and each restore attempt
BEFORE, BASELINE, LEARN, VERIFY, RESTORE = "before", "baseline", "learn", "verify", "restore"
TRIAL_KINDS = (BASELINE, LEARN, VERIFY)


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
    return [rec for _, rec in _numbered(path, repair=repair, warn=warn)]


def read_run_journal(path: Path, *, repair: bool = False, warn: bool = True
                     ) -> list[dict[str, Any]]:
    """:func:`read_journal` of a run's journal.jsonl, checked for lines deleted, repeated
    or moved (:func:`check_sequence`): what resume, report and export read."""
    numbered = _numbered(path, repair=repair, warn=warn)
    check_sequence(path, numbered)
    return [rec for _, rec in numbered]


def check_sequence(path: Path, numbered: list[tuple[int, dict[str, Any]]]) -> None:
    """A run's journal in the order the tuner writes it, else a UsageError naming the
    first line out of it: at most one ``before`` line, ahead of every trial; the trials
    (baseline, learning, verification) numbered by ``index`` 0, 1, 2, ... in file order;
    the baseline trial only first; learning trials numbered 1, 2, 3, ...; nothing after
    the verification trial. A line deleted, repeated or moved breaks one of these, and a
    journal that lost a trial must not be carried on (resume would re-run a trial the
    machine has seen, report and export would count without it). ``restore`` lines, one
    per attempt, may come anywhere."""
    index = learned = 0
    seen_before = verified = False
    for line, rec in numbered:
        kind = rec.get("kind")
        where = f"{path}:{line}"
        if kind == BEFORE:
            if seen_before or index:
                raise _out_of_sequence(where, "a second 'before' line" if seen_before
                                       else "a 'before' line after a trial")
            seen_before = True
            continue
        if kind not in TRIAL_KINDS:
            continue
        trial = rec.get("trial")
        if verified:
            raise _out_of_sequence(where, f"{kind} trial {trial} after the verification "
                                   "trial")
        if rec.get("index") != index:
            raise _out_of_sequence(where, f"{kind} trial {trial} has index "
                                   f"{rec.get('index')!r} where {index} was due")
        if kind == BASELINE and index != 0:
            raise _out_of_sequence(where, "a baseline trial after the first trial")
        if kind == LEARN:
            if trial != learned + 1:
                raise _out_of_sequence(where, f"learning trial {trial!r} where trial "
                                       f"{learned + 1} was due")
            learned += 1
        verified = kind == VERIFY
        index += 1


def _out_of_sequence(where: str, what: str) -> UsageError:
    return UsageError(f"{where}: journal out of sequence: {what} (a line deleted, repeated "
                      "or moved?); the journal is the run's record and is not carried on "
                      "without it")


def _numbered(path: Path, *, repair: bool, warn: bool) -> list[tuple[int, dict[str, Any]]]:
    """The whole records with their line numbers (from 1), as :func:`read_journal`."""
    if not path.exists():
        return []
    raw = path.read_bytes()
    records: list[tuple[int, dict[str, Any]]] = []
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
        records.append((i + 1, rec))
        good_bytes += len(line) + 1
    return records
