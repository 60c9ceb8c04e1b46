from __future__ import annotations

import contextlib
import itertools
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from carlatune.drivers.sim.driver import SimDriver

from carlatune.errors import DriverError, RunLocked, SafetyStop
from carlatune.journal import TrialRecord, read_journal
from carlatune.profile import parse_profile
from carlatune.profile.model import Profile
from carlatune.rundir import RunDir
from carlatune.trial import run_trial, written_values
from carlatune.tuner import CHECKPOINT_EVERY, POLICY_DENSE, ProgressFn, Tuner, policy_due
from tests.toys import LAG_PROFILE, LagPlant, RandomSearch


def profile(text: str = LAG_PROFILE) -> Profile:
    return parse_profile(text, source=Path("lag.yaml"))


def tune(run_path: Path, *, trials: int = 10, plant: LagPlant | None = None,
         text: str = LAG_PROFILE, resume: bool = False,
         wall: Callable[[], float] | None = None,
         progress: ProgressFn | None = None) -> Tuner:
    prof = profile(text)
    driver = SimDriver(plant or LagPlant(noise=0.01), seed=5)
    run = RunDir.existing(run_path) if resume else RunDir.create(run_path, prof.text, {})
    with run, driver:
        tuner = Tuner(prof, driver, RandomSearch(prof.bounds, seed=1), run, trials=trials,
                      progress=progress)
        if wall is not None:
            tuner.wall = wall
        if resume:
            tuner.load_previous()
        tuner.summary_result = tuner.tune()  # type: ignore[attr-defined]
    return tuner


def test_trial_records_and_scores_a_step() -> None:
    prof = profile()
    with SimDriver(LagPlant(), seed=0) as d:
        res = run_trial(d, prof, written_values(prof, {"kp": 4.0}))
    assert res.status == "ok"
    # ends on done (t >= 2 s) rather than at 3 s
    assert res.signals["t"][-1] == pytest.approx(2.0, abs=0.021)
    # steady state kp/(1+kp) = 0.8: the error settles at 0.2
    assert res.signals["y"][-1] == pytest.approx(0.8, abs=0.01)
    assert res.reward == pytest.approx(-res.metrics["iae(y)"])
    assert res.metrics["iae(y)"] == pytest.approx(0.2 * 2.0 + 0.1, abs=0.05)


def test_a_run_journals_baseline_learning_verify_and_restore(tmp_path: Path) -> None:
    tuner = tune(tmp_path / "run", trials=10)
    lines = [json.loads(x) for x in (tmp_path / "run/journal.jsonl").read_text().splitlines()]
    kinds = [r["kind"] for r in lines]
    assert kinds == ["before", "baseline"] + ["learn"] * 10 + ["verify", "restore"]
    # the plant's own settings, read before the first write, are what is put back
    assert lines[0]["values"] == [["kp", 0.0], ["setpoint", 0.0], ["start", 0.0]]
    assert lines[1]["candidate"] == {"kp": 1.0}
    assert lines[-1]["written"] == {"kp": 0.0, "setpoint": 0.0, "start": 0.0}
    assert lines[-1]["status"] == "ok" and lines[-1]["verified"] is True
    lines = lines[1:]
    assert all(r["status"] == "ok" for r in lines)
    ckpt = json.loads((tmp_path / "run/checkpoint.json").read_text())
    assert ckpt["told"] == 10
    assert tuner.learner.recommend() == lines[-2]["candidate"]
    assert len(list((tmp_path / "run/signals").glob("*.npz"))) == 12
    s = tuner.summary_result  # type: ignore[attr-defined]
    assert s.trials == 10 and s.restored and s.baseline_reward == lines[0]["measured_reward"]


def test_failed_trials_are_journaled_and_the_loop_goes_on(tmp_path: Path) -> None:
    # readings above 0.95 are NaN: high gains fail, low gains succeed
    tuner = tune(tmp_path / "run", trials=15, plant=LagPlant(fail_above=0.95))
    learn = tuner.learn_records()
    failed = [r for r in learn if r.status == "failed"]
    assert failed and len(failed) < len(learn)
    assert all("non-finite" in str(r.error) for r in failed)
    for rec in failed:  # told the worst reward measured before it
        before = [r.measured_reward for r in tuner.records[: rec.index]
                  if r.measured_reward is not None]
        assert rec.reward is not None and math.isfinite(rec.reward)
        assert rec.reward == min(before)


class _Told(RandomSearch):
    """RandomSearch that keeps how each trial was told: a reward, or failed."""

    def __init__(self, bounds: Any, *, seed: int = 0) -> None:
        super().__init__(bounds, seed=seed)
        self.told: list[float | None] = []

    def tell(self, candidate: Any, reward: float) -> None:
        super().tell(candidate, reward)
        self.told.append(reward)

    def tell_failed(self, candidate: Any) -> None:
        super().tell_failed(candidate)
        self.told.append(None)


def test_a_failed_trial_is_told_to_the_learner_as_failed_not_as_a_reward(
        tmp_path: Path) -> None:
    prof = profile()
    run = RunDir.create(tmp_path / "run", prof.text, {})
    learner = _Told(prof.bounds, seed=1)
    with run, SimDriver(LagPlant(noise=0.01, fail_above=0.95), seed=5) as driver:
        tuner = Tuner(prof, driver, learner, run, trials=15)
        tuner.tune()
    learn = tuner.learn_records()
    assert any(r.status == "failed" for r in learn)
    assert learner.told == [r.measured_reward if r.status == "ok" else None for r in learn]


def test_resume_replays_failed_trials_as_failed_draw_for_draw(tmp_path: Path) -> None:
    """carla-budget on a plant where high gains fail: a run resumed from its journal alone
    (no checkpoint) retells the failures as failures and ends with the unbroken journal.
    The run may fail several trials in a row: that is what is replayed."""
    from carlatune.learners import make_learner

    prof = profile(LAG_PROFILE + "safety:\n  max_failures: 12\n")

    def run_it(path: Path, trials: int, resume: bool = False) -> Tuner:
        run = RunDir.existing(path) if resume else RunDir.create(path, prof.text, {})
        learner = make_learner("carla-budget", prof.bounds, seed=2,
                               hints={"baseline": dict(prof.baseline), "trials": 12})
        with run, SimDriver(LagPlant(noise=0.01, fail_above=0.9), seed=5) as driver:
            tuner = Tuner(prof, driver, learner, run, trials=trials)
            if resume:
                tuner.load_previous()
            tuner.tune()
        return tuner

    whole = run_it(tmp_path / "whole", 12)
    assert any(r.status == "failed" for r in whole.learn_records())
    run_it(tmp_path / "broken", 12)
    path = tmp_path / "broken/journal.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:2 + 9]))  # before, baseline, 9 learning trials
    (tmp_path / "broken/checkpoint.json").unlink()
    run_it(tmp_path / "broken", 12, resume=True)
    assert _journal(tmp_path / "broken") == _journal(tmp_path / "whole")


def test_repeated_failures_end_the_run_and_restore(tmp_path: Path) -> None:
    text = LAG_PROFILE.replace("baseline: 1.0", "baseline: 0.2")
    with pytest.raises(DriverError, match="3 trials in a row failed"):
        tune(tmp_path / "run", trials=30, plant=LagPlant(fail_above=0.2), text=text)
    lines = read_journal(tmp_path / "run/journal.jsonl")
    assert lines[-1]["kind"] == "restore" and lines[-1]["status"] == "ok"


def test_a_failing_baseline_is_a_safety_stop(tmp_path: Path) -> None:
    with pytest.raises(SafetyStop, match="baseline trial failed"):
        tune(tmp_path / "run", plant=LagPlant(fail_above=0.1))


def _journal(path: Path) -> list[dict[str, object]]:
    drop = {"started", "ended"}
    return [{k: v for k, v in r.items() if k not in drop}
            for r in read_journal(path / "journal.jsonl")]


@pytest.mark.parametrize(("cut", "told"), [(1, 0), (4, 3), (7, 6), (7, 1)])
def test_resume_after_a_crash_gives_the_unbroken_journal(tmp_path: Path, cut: int,
                                                         told: int) -> None:
    tune(tmp_path / "whole", trials=8)
    tune(tmp_path / "broken", trials=8)
    # a crash after `cut` learning trials: later lines gone, the checkpoint `told` trials in
    # (checkpoints are spaced in time, so it may be several trials behind the journal)
    path = tmp_path / "broken/journal.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    # the machine's values before the run, the baseline trial, `cut` learning trials
    path.write_text("".join(lines[: cut + 2]) + lines[cut + 2][:17])  # torn last line
    ckpt = json.loads((tmp_path / "broken/checkpoint.json").read_text())
    replay = RandomSearch(profile().bounds, seed=1)
    for rec in read_journal(path)[2:told + 2]:
        replay.tell(replay.ask(), float(rec["reward"]))
    ckpt.update(told=told, learner=replay.state_dict())
    (tmp_path / "broken/checkpoint.json").write_text(json.dumps(ckpt))
    tune(tmp_path / "broken", trials=8, resume=True)
    assert _journal(tmp_path / "broken") == _journal(tmp_path / "whole")


class _Counting:
    """Counts the checkpoints a tuner writes, by the number of trials each had seen."""

    def __init__(self) -> None:
        self.told: list[int] = []

    def wrap(self, tuner: Tuner) -> None:
        write = tuner.checkpoint

        def counted() -> None:
            write()
            self.told.append(len(tuner.learn_records()))
        tuner.checkpoint = counted  # type: ignore[method-assign]


def _counted_tune(path: Path, wall: Callable[[], float], trials: int = 10,
                  stop_after: int | None = None) -> list[int]:
    counter = _Counting()

    def progress(rec: TrialRecord, tuner: Tuner) -> None:
        if rec.kind == "baseline":  # before any learning trial
            counter.wrap(tuner)
        if rec.kind == "learn" and rec.trial == stop_after:
            raise KeyboardInterrupt  # as a Ctrl-C between two trials

    with contextlib.suppress(KeyboardInterrupt):
        tune(path, trials=trials, wall=wall, progress=progress)
    return counter.told


def test_checkpoints_are_spaced_in_wall_time_and_written_on_the_way_out(
        tmp_path: Path) -> None:
    # a clock that never moves: the first learning trial's checkpoint, then the final one
    assert _counted_tune(tmp_path / "frozen", lambda: 0.0) == [1, 10]
    # a clock a whole interval further on at every look: every trial
    ticks = iter(range(1000))
    assert _counted_tune(tmp_path / "slow",
                         lambda: next(ticks) * CHECKPOINT_EVERY) == list(range(1, 11))
    # interrupted after trial 6: the checkpoint catches up on the way out, and it matches
    # the journal, so export and resume see all six trials
    assert _counted_tune(tmp_path / "stopped", lambda: 0.0, stop_after=6) == [1, 6]
    ckpt = json.loads((tmp_path / "stopped/checkpoint.json").read_text())
    assert ckpt["told"] == 6
    assert read_journal(tmp_path / "stopped/journal.jsonl")[-1]["kind"] == "restore"


def test_a_second_process_is_refused(tmp_path: Path) -> None:
    run = RunDir.create(tmp_path / "run", "x", {})
    with run, pytest.raises(RunLocked), RunDir.existing(tmp_path / "run"):
        pass


def test_run_files_get_ordinary_permissions(tmp_path: Path) -> None:
    import os

    tune(tmp_path / "run", trials=2)
    mask = os.umask(0)
    os.umask(mask)
    for name in ("meta.json", "checkpoint.json", "profile.yaml"):
        assert (tmp_path / "run" / name).stat().st_mode & 0o777 == 0o666 & ~mask


def test_policy_lines_thin_out_after_the_first_few_hundred_trials() -> None:
    budget = 10 * POLICY_DENSE
    due = [t for t in range(1, budget + 1) if policy_due(t, budget)]
    assert due[:POLICY_DENSE] == list(range(1, POLICY_DENSE + 1))  # every one at first
    assert due[-1] == budget  # the final policy is always there
    gaps = [b - a for a, b in itertools.pairwise(due)]
    assert max(gaps) <= budget // POLICY_DENSE  # never coarser than 1 in 10 here
    assert len(due) < budget / 3  # but far fewer density evaluations than trials
    assert [t for t in range(1, 8) if policy_due(t, 7)] == list(range(1, 8))


def test_a_short_run_has_a_policy_line_per_learning_trial(tmp_path: Path) -> None:
    tune(tmp_path / "run", trials=7)
    lines = read_journal(tmp_path / "run/policy.jsonl")
    assert [line["trial"] for line in lines] == list(range(1, 8))
