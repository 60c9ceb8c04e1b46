"""A run directory in a format this version does not write is never read as if it were: a
learner state of another version, or without a field this version always writes, is left
aside and the learner rebuilt from the journal (a recovery: the run goes on as if never
cut); a journal with trials but without its first line (what the machine held) is refused,
with nothing written."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path
from typing import Any

import pytest

from carlatune.errors import UsageError
from carlatune.journal import read_journal
from carlatune.session import DRY_RUN, execute, execute_resume, plan, plan_resume

TRIALS = 6
CUT = 4  # journal lines kept: before, baseline, two learning trials


def _strip(run: Path) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in ("started", "ended", "duration")}
            for r in read_journal(run / "journal.jsonl")]


def _whole_and_cut(name: str, tmp_path: Path) -> tuple[Path, Path]:
    whole = tmp_path / "whole"
    execute(plan(name, mode=DRY_RUN, trials=TRIALS, seed=2, out=whole))
    cut = tmp_path / "cut"
    shutil.copytree(whole, cut, ignore=shutil.ignore_patterns("lock", "gains.yaml"))
    lines = (cut / "journal.jsonl").read_text().splitlines(keepends=True)
    (cut / "journal.jsonl").write_text("".join(lines[:CUT]))
    return whole, cut


def _edit_checkpoint(cut: Path, edit: Any) -> None:
    path = cut / "checkpoint.json"
    ckpt = json.loads(path.read_text())
    edit(ckpt["learner"])
    path.write_text(json.dumps(ckpt))


@pytest.mark.parametrize(("name", "edit"), [
    ("dc-motor", lambda s: s.update(version=1)),
    ("dc-motor", lambda s: s.pop("best")),
    ("reservoirs", lambda s: s.pop("phase_best")),
], ids=["version-1", "carla-without-best", "escarla-without-phase-best"])
def test_a_state_this_version_does_not_write_is_rebuilt_from_the_journal(
        name: str, edit: Any, tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="carlatune")
    whole, cut = _whole_and_cut(name, tmp_path)
    _edit_checkpoint(cut, edit)
    execute_resume(plan_resume(cut))
    assert "checkpoint not used" in caplog.text
    assert _strip(cut) == _strip(whole)


def test_a_journal_without_its_before_line_is_refused(tmp_path: Path) -> None:
    _, cut = _whole_and_cut("dc-motor", tmp_path)
    journal = cut / "journal.jsonl"
    lines = journal.read_text().splitlines(keepends=True)
    assert json.loads(lines[0])["kind"] == "before"
    journal.write_text("".join(lines[1:]))
    kept = journal.read_bytes()
    with pytest.raises(UsageError, match=r"journal.jsonl: trials but no line of what the "
                                         r"machine held before the run \(kind: before\)"):
        execute_resume(plan_resume(cut))
    assert journal.read_bytes() == kept
