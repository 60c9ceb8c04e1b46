"""The append-only journal of a run: one JSON object per line, one line per trial.

A line is written whole, flushed and fsynced before the learner hears of the trial, so a
completed trial is never lost. A crash in the middle of a write leaves a torn last line:
:func:`read_journal` detects it, drops it (truncating the file) and warns, and the run
repeats that trial, which was not completed. Any other damage is an error naming the
file and line: a line that is not JSON, and, in a run's journal
(:func:`read_run_journal`), a line that is not a record of this version (a key missing,
unknown or of the wrong type) and a line deleted, repeated or moved.

A run journal's lines are typed records (:data:`Record`): what the machine held before
the first write (:class:`BeforeRecord`), each trial (:class:`TrialRecord`) and each restore
attempt (:class:`RestoreRecord`). Their ``kind`` and ``status`` are str-valued enums, so
the JSON on disk is plain strings: ``to_json`` gives the very object the line holds.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, ClassVar

from carlatune.errors import UsageError

log = logging.getLogger("carlatune.journal")


class Kind(StrEnum):
    """The kinds of a run journal's lines (carlatune.tuner writes them): what the machine
    held before the first write, the four kinds of trial, and each restore attempt."""

    BEFORE = "before"
    BASELINE = "baseline"
    #: the start values of a run given ``--start`` (meta.json ``start``), measured on
    #: their own right after the baseline
    START = "start"
    LEARN = "learn"
    VERIFY = "verify"
    RESTORE = "restore"


class Status(StrEnum):
    """How a trial ended (a restore attempt is ok or failed)."""

    OK = "ok"
    #: the machine or the link failed, or the reward could not be computed
    FAILED = "failed"
    #: a safety limit stopped the trial: a bad candidate
    ABORTED = "aborted"


BEFORE, BASELINE, START, LEARN, VERIFY, RESTORE = (Kind.BEFORE, Kind.BASELINE, Kind.START,
                                                   Kind.LEARN, Kind.VERIFY, Kind.RESTORE)
TRIAL_KINDS = (BASELINE, START, LEARN, VERIFY)


@dataclass(frozen=True)
class BeforeRecord:
    """What the machine held on every channel the run writes, before its first write."""

    kind: ClassVar[Kind] = BEFORE
    #: channel -> value, in put-back order (on disk a list of pairs: the journal is written
    #: with sorted keys and the order is part of the record)
    values: dict[str, float]
    #: the channels read from the machine (the rest are the profile's values)
    read: tuple[str, ...]
    ended: str

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind.value, "values": [[c, v] for c, v in self.values.items()],
                "read": list(self.read), "ended": self.ended}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], where: str) -> BeforeRecord:
        f = _Fields(obj, where, _KEYS[BEFORE])
        return cls(f.pairs("values"), tuple(f.names("read")), f.text("ended"))


@dataclass(frozen=True)
class TrialRecord:
    """One trial: the baseline, the start (``--start``), a learning trial or the
    verification trial."""

    #: the trial's place among the run's trials (0, 1, 2, ... in file order)
    index: int
    kind: Kind
    #: 0 for the baseline and the start, the learning trial's number (from 1), the
    #: verification trial numbered as the last learning trial
    trial: int
    candidate: dict[str, float]
    #: the channel values the candidate wrote (its parameters and any derived values)
    written: dict[str, float]
    status: Status
    #: the reward the trial scored (None: it did not complete)
    measured_reward: float | None
    #: the reward the learner was told (the penalty for a trial that did not complete;
    #: a baseline, start or verification trial is told nothing, and records its measured
    #: reward)
    reward: float | None
    metrics: dict[str, float]
    error: str | None
    duration: float
    started: str
    ended: str

    def to_json(self) -> dict[str, Any]:
        return {"index": self.index, "kind": self.kind.value, "trial": self.trial,
                "candidate": self.candidate, "written": self.written,
                "status": self.status.value, "measured_reward": self.measured_reward,
                "reward": self.reward, "metrics": self.metrics, "error": self.error,
                "duration": self.duration, "started": self.started, "ended": self.ended}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], where: str) -> TrialRecord:
        f = _Fields(obj, where, _KEYS[LEARN])
        kind = f.kind()
        reward = f.number_or_none("reward")
        if kind == LEARN and reward is None:
            raise f.error("reward", "a learning trial's told reward is a number, got null")
        return cls(index=f.count("index"), kind=kind, trial=f.count("trial"),
                   candidate=f.numbers("candidate"), written=f.numbers("written"),
                   status=f.status(tuple(Status)),
                   measured_reward=f.number_or_none("measured_reward"), reward=reward,
                   metrics=f.numbers("metrics"), error=f.text_or_none("error"),
                   duration=f.number("duration"), started=f.text("started"),
                   ended=f.text("ended"))


@dataclass(frozen=True)
class RestoreRecord:
    """One attempt at putting back what the machine held before the run."""

    kind: ClassVar[Kind] = RESTORE
    #: channel -> the value put back, in put-back order
    written: dict[str, float]
    status: Status
    error: str | None
    #: True: every channel read back right; None: right as far as the medium tells, the
    #: rest sent, not verified; False: not sent, or read back wrong
    verified: bool | None
    #: channels not read back (the medium cannot tell, or the attempt failed first)
    unverified: tuple[str, ...]
    #: channels not known to be put back (the ones to check on the machine)
    not_put_back: tuple[str, ...]
    #: 1, 2, ... within one restore window
    attempt: int
    ended: str

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind.value, "written": self.written,
                "status": self.status.value, "error": self.error, "verified": self.verified,
                "unverified": list(self.unverified), "not_put_back": list(self.not_put_back),
                "attempt": self.attempt, "ended": self.ended}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], where: str) -> RestoreRecord:
        f = _Fields(obj, where, _KEYS[RESTORE])
        return cls(written=f.numbers("written"), status=f.status((Status.OK, Status.FAILED)),
                   error=f.text_or_none("error"), verified=f.flag_or_none("verified"),
                   unverified=tuple(f.names("unverified")),
                   not_put_back=tuple(f.names("not_put_back")), attempt=f.count("attempt"),
                   ended=f.text("ended"))


#: a line of a run's journal
Record = BeforeRecord | TrialRecord | RestoreRecord

_TRIAL_KEYS = frozenset({"index", "kind", "trial", "candidate", "written", "status",
                         "measured_reward", "reward", "metrics", "error", "duration",
                         "started", "ended"})
#: every key of a line of each kind: all of them always written
_KEYS: dict[Kind, frozenset[str]] = {
    BEFORE: frozenset({"kind", "values", "read", "ended"}),
    BASELINE: _TRIAL_KEYS, START: _TRIAL_KEYS, LEARN: _TRIAL_KEYS, VERIFY: _TRIAL_KEYS,
    RESTORE: frozenset({"kind", "written", "status", "error", "verified", "unverified",
                        "not_put_back", "attempt", "ended"}),
}


def record_from_json(obj: Mapping[str, Any], where: str) -> Record:
    """The record a run journal's line holds; a UsageError naming ``where`` (file:line)
    and the key for a line that is not one of this version's records."""
    kind = _Fields(obj, where, None).kind()
    if kind == BEFORE:
        return BeforeRecord.from_json(obj, where)
    if kind == RESTORE:
        return RestoreRecord.from_json(obj, where)
    return TrialRecord.from_json(obj, where)


class _Fields:
    """A line's values, each checked for its type as it is taken: the first one wrong is
    an error naming the line and its key."""

    #: how a non-finite float is stored (:func:`_clean`)
    NON_FINITE = ("inf", "-inf", "nan")

    def __init__(self, obj: Mapping[str, Any], where: str,
                 keys: frozenset[str] | None) -> None:
        self.obj, self.where = obj, where
        if keys is not None:
            missing, unknown = sorted(keys - set(obj)), sorted(set(obj) - keys)
            kind = obj.get("kind")
            if missing:
                raise self.error(missing[0], f"missing from a {kind} line")
            if unknown:
                raise self.error(unknown[0], f"not a key of a {kind} line (keys: "
                                 f"{', '.join(sorted(keys))})")

    def error(self, key: str, what: str) -> UsageError:
        return UsageError(f"{self.where}: malformed journal record: {key}: {what}")

    def _wrong(self, key: str, expected: str, value: Any) -> UsageError:
        return self.error(key, f"expected {expected}, got {json.dumps(value)[:60]}")

    def kind(self) -> Kind:
        value = self.obj.get("kind")
        if not isinstance(value, str) or value not in set(Kind):
            raise self._wrong("kind", f"one of {', '.join(Kind)}", value)
        return Kind(value)

    def status(self, allowed: tuple[Status, ...]) -> Status:
        value = self.obj["status"]
        if not isinstance(value, str) or value not in allowed:
            raise self._wrong("status", f"one of {', '.join(allowed)}", value)
        return Status(value)

    def count(self, key: str) -> int:
        value = self.obj[key]
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise self._wrong(key, "a whole number >= 0", value)
        return value

    def _number(self, key: str, value: Any) -> float:
        if isinstance(value, str) and value in self.NON_FINITE:
            return float(value)
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise self._wrong(key, "a number", value)
        return value

    def number(self, key: str) -> float:
        return self._number(key, self.obj[key])

    def number_or_none(self, key: str) -> float | None:
        value = self.obj[key]
        return None if value is None else self._number(key, value)

    def numbers(self, key: str) -> dict[str, float]:
        value = self.obj[key]
        if not isinstance(value, dict):
            raise self._wrong(key, "an object of numbers", value)
        return {str(k): self._number(f"{key}.{k}", v) for k, v in value.items()}

    def pairs(self, key: str) -> dict[str, float]:
        value = self.obj[key]
        if not isinstance(value, list) or not all(
                isinstance(p, list) and len(p) == 2 and isinstance(p[0], str) for p in value):
            raise self._wrong(key, "a list of [channel, value] pairs", value)
        return {c: self._number(f"{key}.{c}", v) for c, v in value}

    def names(self, key: str) -> list[str]:
        value = self.obj[key]
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self._wrong(key, "a list of channel names", value)
        return list(value)

    def text(self, key: str) -> str:
        value = self.obj[key]
        if not isinstance(value, str):
            raise self._wrong(key, "a string", value)
        return value

    def text_or_none(self, key: str) -> str | None:
        value = self.obj[key]
        return None if value is None else self.text(key)

    def flag_or_none(self, key: str) -> bool | None:
        value = self.obj[key]
        if value is not None and not isinstance(value, bool):
            raise self._wrong(key, "true, false or null", value)
        return value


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
    with os.fdopen(_open_own(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT), "w",
                   encoding="utf-8") as fh:
        fh.write(line)
        fh.flush()
        if durable:
            os.fsync(fh.fileno())


def _open_own(path: Path, flags: int) -> int:
    """A descriptor of the run's own file at ``path``, never of what a symlink there points
    to: a record appended through one would land in a file outside the run (or a file of
    another run), and the run's own record would miss it. A symlink is one line, exit 2."""
    try:
        return os.open(path, flags | os.O_NOFOLLOW, 0o666)
    except OSError:
        if path.is_symlink():
            raise UsageError(f"{path}: a symlink, not the run's own file: refused (a run "
                             "directory holds its records itself)") from None
        raise


def read_journal(path: Path, *, repair: bool = False, warn: bool = True
                 ) -> list[dict[str, Any]]:
    """All whole records. A torn last line is dropped with a warning (unless ``warn`` is
    False, for a look ahead of the read that repairs it) and cut from the file when
    ``repair``; a bad line elsewhere means the file was edited: an error."""
    return [rec for _, rec in _numbered(path, repair=repair, warn=warn)]


def append_record(path: Path, record: Record) -> None:
    """Append a run journal's line, fsynced (:func:`append`)."""
    append(path, record.to_json())


def read_run_journal(path: Path, *, repair: bool = False, warn: bool = True,
                     started: bool = False) -> list[Record]:
    """:func:`read_journal` of a run's journal.jsonl, each line read as its record
    (:func:`record_from_json`) and the whole checked for lines deleted, repeated or moved
    (:func:`check_sequence`; ``started``: the run was given a start, meta.json's
    ``start``): what resume, report and export read."""
    numbered = [(line, record_from_json(obj, f"{path}:{line}"))
                for line, obj in _numbered(path, repair=repair, warn=warn)]
    check_sequence(path, numbered, started=started)
    return [rec for _, rec in numbered]


def check_sequence(path: Path, numbered: Iterable[tuple[int, Record]], *,
                   started: bool = False) -> None:
    """A run's journal in the order the tuner writes it, else a UsageError naming the
    first line out of it: at most one ``before`` line, ahead of every trial; the trials
    (baseline, start, learning, verification) numbered by ``index`` 0, 1, 2, ... in file
    order; the baseline trial only first; a start trial only in a run given a start
    (``started``), only one, right after the baseline; learning trials numbered 1, 2, 3,
    ...; nothing after the verification trial. A line deleted, repeated or moved breaks
    one of these, and a journal that lost a trial must not be carried on (resume would
    re-run a trial the machine has seen, report and export would count without it).
    ``restore`` lines, one per attempt, may come anywhere. A run given a start whose
    journal has no start line is a run of a version that did not measure it: its
    learning trials follow the baseline, and that is in sequence."""
    index = learned = 0
    seen_before = verified = False
    previous: Kind | None = None
    for line, rec in numbered:
        where = f"{path}:{line}"
        if isinstance(rec, BeforeRecord):
            if seen_before or index:
                raise _out_of_sequence(where, "a second 'before' line" if seen_before
                                       else "a 'before' line after a trial")
            seen_before = True
            continue
        if not isinstance(rec, TrialRecord):
            continue
        kind, trial = rec.kind.value, rec.trial
        if verified:
            raise _out_of_sequence(where, f"{kind} trial {trial} after the verification "
                                   "trial")
        if rec.index != index:
            raise _out_of_sequence(where, f"{kind} trial {trial} has index "
                                   f"{rec.index!r} where {index} was due")
        if rec.kind == BASELINE and index != 0:
            raise _out_of_sequence(where, "a baseline trial after the first trial")
        if rec.kind == START:
            if not started:
                raise _out_of_sequence(where, "a start trial in a run given no start "
                                       "(meta.json has no 'start')")
            if previous != BASELINE or trial != 0:
                raise _out_of_sequence(where, "a start trial not right after the baseline "
                                       "trial" if previous != BASELINE else
                                       f"a start trial numbered {trial!r}, not 0")
        if rec.kind == LEARN:
            if trial != learned + 1:
                raise _out_of_sequence(where, f"learning trial {trial!r} where trial "
                                       f"{learned + 1} was due")
            learned += 1
        verified = rec.kind == VERIFY
        previous = rec.kind
        index += 1


def _out_of_sequence(where: str, what: str) -> UsageError:
    return UsageError(f"{where}: journal out of sequence: {what} (a line deleted, repeated "
                      "or moved?); the journal is the run's record and is not carried on "
                      "without it")


def _numbered(path: Path, *, repair: bool, warn: bool) -> list[tuple[int, dict[str, Any]]]:
    """The whole records with their line numbers (from 1), as :func:`read_journal`."""
    if not os.path.lexists(path):
        return []
    with os.fdopen(_open_own(path, os.O_RDONLY), "rb") as fh:
        raw = fh.read()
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
                    with os.fdopen(_open_own(path, os.O_RDWR), "r+b") as fh:
                        fh.truncate(good_bytes)
                        fh.flush()
                        os.fsync(fh.fileno())
                break
            raise UsageError(f"{path}:{i + 1}: corrupt journal line: {err}") from err
        records.append((i + 1, rec))
        good_bytes += len(line) + 1
    return records
