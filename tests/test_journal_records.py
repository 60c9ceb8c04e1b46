"""A run journal's lines are typed records (carlatune/journal.py): each line a run writes
reads back as its record and writes out as the very same bytes; a line that is not one of
this version's records is refused naming the file, the line and the key, by the reading and
by every command that reads a run."""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from carlatune.cli import main
from carlatune.errors import UsageError
from carlatune.journal import (
    BeforeRecord,
    Kind,
    RestoreRecord,
    Status,
    TrialRecord,
    append_record,
    read_journal,
    read_run_journal,
    record_from_json,
)
from tests.toys import LAG_PROFILE


def invoke(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.stdout, r.stderr


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dry run of 4 learning trials: before, baseline, learn 1..4, verify, restore."""
    folder = tmp_path_factory.mktemp("finished")
    profile = folder / "lag.yaml"
    profile.write_text(LAG_PROFILE)
    code, _, err = invoke("dry-run", str(profile), "--trials", "4", "--seed", "3", "--out",
                          str(folder / "run"), "--quiet")
    assert code == 0, err
    return folder / "run"


def test_every_line_reads_as_its_record_and_writes_out_as_the_same_bytes(
        finished: Path, tmp_path: Path) -> None:
    journal = finished / "journal.jsonl"
    records = read_run_journal(journal)
    assert [type(r) for r in records] == [BeforeRecord, *[TrialRecord] * 6, RestoreRecord]
    assert [r.kind for r in records] == ["before", "baseline", *["learn"] * 4, "verify",
                                         "restore"]
    assert all(r.status is Status.OK for r in records if not isinstance(r, BeforeRecord))
    copy = tmp_path / "journal.jsonl"
    for rec in records:
        append_record(copy, rec)
    assert copy.read_bytes() == journal.read_bytes()


def test_a_non_finite_metric_is_stored_as_text_and_reads_back_as_the_float(
        tmp_path: Path) -> None:
    rec = TrialRecord(index=0, kind=Kind.BASELINE, trial=0, candidate={"kp": 1.0},
                      written={"kp": 1.0}, status=Status.OK, measured_reward=-2.5,
                      reward=-2.5, metrics={"settling_time(y)": math.inf}, error=None,
                      duration=1.0, started="s", ended="e")
    path = tmp_path / "journal.jsonl"
    append_record(path, rec)
    assert '"settling_time(y)": "inf"' in path.read_text()
    assert read_run_journal(path) == [rec]


Edit = Callable[[dict[str, Any]], None]
#: (what is done to a line, the line (from 1), the message after "malformed journal
#: record: "); line 1 is 'before', 2 the baseline, 3 + k learning trial k + 1, 8 the restore
MALFORMED: dict[str, tuple[Edit, int, str]] = {
    "a key deleted": (lambda r: r.pop("status"), 4, "status: missing from a learn line"),
    "a key added": (lambda r: r.update(note="mine"), 3,
                    "note: not a key of a learn line (keys: candidate, duration, "),
    "a trial number as text": (lambda r: r.update(trial="2"), 4,
                               'trial: expected a whole number >= 0, got "2"'),
    "an unknown status": (lambda r: r.update(status="fine"), 5,
                          'status: expected one of ok, failed, aborted, got "fine"'),
    "an unknown kind": (lambda r: r.update(kind="rehearsal"), 5,
                        'kind: expected one of before, baseline, start, learn, verify, restore, '
                        'got "rehearsal"'),
    "a learning trial told no reward": (lambda r: r.update(reward=None), 6,
                                        "reward: a learning trial's told reward is a "
                                        "number, got null"),
    "a candidate value as text": (lambda r: r["candidate"].update(kp="1.5"), 3,
                                  'candidate.kp: expected a number, got "1.5"'),
    "before values as a mapping": (lambda r: r.update(values={"kp": 1.0}), 1,
                                   "values: expected a list of [channel, value] pairs"),
    "a restore verified as text": (lambda r: r.update(verified="yes"), 8,
                                   'verified: expected true, false or null, got "yes"'),
    "a restore aborted": (lambda r: r.update(status="aborted"), 8,
                          'status: expected one of ok, failed, got "aborted"'),
}


def _malformed(finished: Path, tmp_path: Path, edit: Edit, line: int) -> Path:
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    journal = run / "journal.jsonl"
    lines = journal.read_text().splitlines(keepends=True)
    rec = json.loads(lines[line - 1])
    edit(rec)
    lines[line - 1] = json.dumps(rec, sort_keys=True) + "\n"
    journal.write_text("".join(lines))
    return run


@pytest.mark.parametrize("name", MALFORMED)
def test_a_line_that_is_not_a_record_is_refused_naming_file_line_and_key(
        finished: Path, tmp_path: Path, name: str) -> None:
    edit, line, message = MALFORMED[name]
    journal = _malformed(finished, tmp_path, edit, line) / "journal.jsonl"
    with pytest.raises(UsageError) as err:
        read_run_journal(journal)
    assert str(err.value).startswith(f"{journal}:{line}: malformed journal record: {message}")
    # the plain reading (policy, apply lines) knows no record types
    assert len(read_journal(journal)) == 8


@pytest.mark.parametrize("command", ["resume", "export"])
def test_resume_and_export_refuse_it_in_one_line_and_change_nothing(
        finished: Path, tmp_path: Path, command: str) -> None:
    edit, line, message = MALFORMED["a trial number as text"]
    run = _malformed(finished, tmp_path, edit, line)
    (run / "gains.yaml").unlink()
    before = (run / "journal.jsonl").read_bytes()
    code, out, err = invoke(command, str(run))
    assert code == 2, err
    assert err == (f"carlatune: error: {run / 'journal.jsonl'}:{line}: malformed journal "
                   f"record: {message}\n")
    assert out == ""
    assert (run / "journal.jsonl").read_bytes() == before
    assert not (run / "gains.yaml").exists()


def test_the_enums_are_the_strings_on_disk() -> None:
    assert [str(k) for k in Kind] == ["before", "baseline", "start", "learn", "verify",
                                    "restore"]
    assert [str(s) for s in Status] == ["ok", "failed", "aborted"]
    obj = {"kind": "restore", "written": {"kp": 1.0}, "status": "failed", "error": "lost",
           "verified": False, "unverified": ["kp"], "not_put_back": ["kp"], "attempt": 2,
           "ended": "e"}
    rec = record_from_json(obj, "j:1")
    assert isinstance(rec, RestoreRecord) and rec.status is Status.FAILED
    assert rec.to_json() == obj
