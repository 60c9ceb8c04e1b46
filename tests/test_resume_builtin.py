"""A crash at any instant of any built-in profile, then ``resume``: the journal of an unbroken
run of the same seed, trial for trial and value for value.

A kill -9 leaves the run directory as it was at that instant: the journal up to the last
fsynced line (maybe with a torn line after it) and the checkpoint of some earlier trial
(checkpoints are a cache, spaced in time). The crash is made here by copying the run
directory at chosen trials while an unbroken run goes on, which reaches every such state
without the luck a timed kill needs; tests/test_cli_tune.py kills real processes.
"""

from __future__ import annotations

import json
import random
import shutil
from pathlib import Path
from typing import Any

import pytest

from carlatune.journal import TrialRecord, read_journal
from carlatune.profile import load_profile
from carlatune.profile.load import builtin_names
from carlatune.rundir import RunDir
from carlatune.session import DRY_RUN, execute_resume, plan, plan_resume
from carlatune.tuner import Tuner

SIM_PROFILES = [n for n in builtin_names() if load_profile(n).driver_kind == "sim"]
TRIALS = 12


def _strip(run: Path) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in ("started", "ended")}
            for r in read_journal(run / "journal.jsonl")]


def _run_with_snapshots(name: str, seed: int, out: Path, at: list[int]
                        ) -> dict[int, Path]:
    """An unbroken dry run that copies its run directory after each journal line in ``at``
    (the baseline is line 1), each copy with the checkpoint of a random earlier trial."""
    rng = random.Random(seed)
    p = plan(name, mode=DRY_RUN, trials=TRIALS, seed=seed, out=out / "whole")
    run = RunDir.create(p.run_path, p.profile.text, p.meta)
    copies: dict[int, Path] = {}
    checkpoints: list[str | None] = [None]

    def snapshot(rec: TrialRecord, tuner: Tuner) -> None:
        tuner.checkpoint()  # the checkpoint as of now: one of the states a crash can keep
        checkpoints.append((run.path / "checkpoint.json").read_text())
        lines = len(read_journal(run.journal_path)) - 1  # the 'before' line not counted
        if lines in at:
            copy = out / f"cut-{lines}"
            shutil.copytree(run.path, copy, ignore=shutil.ignore_patterns("lock"))
            kept = rng.choice(checkpoints)
            if kept is None:
                (copy / "checkpoint.json").unlink(missing_ok=True)
            else:
                (copy / "checkpoint.json").write_text(kept)
            if rng.random() < 0.5:  # killed in the middle of the next line
                with (copy / "journal.jsonl").open("a") as fh:
                    fh.write('{"candidate": {"')
            copies[lines] = copy

    with run, p.driver:
        Tuner(p.profile, p.driver, p.learner, run, trials=p.trials, progress=snapshot).tune()
    return copies


@pytest.mark.parametrize("name", SIM_PROFILES)
def test_a_crash_anywhere_then_resume_gives_the_unbroken_journal(name: str,
                                                                 tmp_path: Path) -> None:
    seed = 5
    at = sorted(random.Random(name).sample(range(1, TRIALS + 2), 3))
    copies = _run_with_snapshots(name, seed, tmp_path, at)
    whole = _strip(tmp_path / "whole")
    assert sorted(copies) == at
    for lines, copy in copies.items():
        execute_resume(plan_resume(copy))
        assert _strip(copy) == whole, f"{name}: resumed after journal line {lines}"
    # the unbroken run's parameters are in the profile's order, not sorted
    ckpt = json.loads((tmp_path / "whole" / "checkpoint.json").read_text())
    assert [b[0] for b in ckpt["learner"]["bounds"]] == list(load_profile(name).parameters)
