"""Outages and signals in the loop, in one process on a simulated plant: a link that goes
down for a while (every request refused, as a restarted server), during the trials and
during the restore; signals during the restore. Everything runs on the plant's virtual
clock, so waits are counted, never timed."""

from __future__ import annotations

import itertools
import logging
import os
import signal
from collections.abc import Mapping, Sequence
from pathlib import Path

import pytest
from carlatune.drivers.sim.driver import SimDriver

from carlatune.errors import DriverError, LinkError
from carlatune.journal import TrialRecord, read_journal
from carlatune.profile import parse_profile
from carlatune.rundir import RunDir
from carlatune.signals import Interrupted, interrupting
from carlatune.tuner import Summary, Tuner, backoff
from tests.toys import LAG_PROFILE, LagPlant, RandomSearch

OPERATOR = {"kp": 2.5, "setpoint": 0.25, "start": 0.0}
CHANNELS = list(OPERATOR)


class Outage(SimDriver):
    """The toy plant behind a link that can go down: while the virtual clock is before
    ``back_at`` every request is refused. The test starts an outage from a progress hook,
    after a given trial."""

    def __init__(self) -> None:
        super().__init__(LagPlant(), seed=0)
        self._latched.update(OPERATOR)  # the machine's own settings before the run
        self.back_at = -1.0
        self.refused = 0
        self.writes: list[dict[str, float]] = []

    def down_for(self, seconds: float) -> None:
        self.back_at = self.clock.now() + seconds

    def _check(self) -> None:
        if self.clock.now() < self.back_at:
            self.refused += 1
            raise LinkError("connection to tcp://127.0.0.1:5020 failed: Connection refused")

    def _write(self, values: Mapping[str, float]) -> None:
        self._check()
        self.writes.append(dict(values))
        super()._write(values)

    def _read(self, names: Sequence[str]) -> Mapping[str, float]:
        self._check()
        return super()._read(names)

    def _read_back(self, names: Sequence[str]) -> Mapping[str, float]:
        self._check()
        return super()._read_back(names)


def tune(tmp_path: Path, driver: Outage, *, trials: int, after: str, outage: float,
         text: str = LAG_PROFILE) -> tuple[Tuner, Summary | None]:
    """Run the loop; the link goes down for ``outage`` seconds after the trial ``after``
    names ("learn 2", "verify")."""
    prof = parse_profile(text, source=Path("lag.yaml"))
    kind, number = after.split() if " " in after else (after, None)

    def hook(rec: TrialRecord, tuner: Tuner) -> None:
        if rec.kind == kind and (number is None or rec.trial == int(number)):
            driver.down_for(outage)

    run_dir = RunDir.create(tmp_path / "run", prof.text, {})
    with run_dir, driver:
        tuner = Tuner(prof, driver, RandomSearch(prof.bounds, seed=2), run_dir,
                      trials=trials, progress=hook)
        summary = tuner.tune()
    return tuner, summary


def restores(tmp_path: Path) -> list[dict[str, object]]:
    return [r for r in read_journal(tmp_path / "run" / "journal.jsonl")
            if r["kind"] == "restore"]


def test_the_backoff_doubles_from_half_a_second_up_to_five() -> None:
    assert [backoff(n) for n in range(1, 8)] == [0.5, 1.0, 2.0, 4.0, 5.0, 5.0, 5.0]
    assert backoff(10_000) == 5.0


def test_the_restore_keeps_trying_until_the_machine_answers_again(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    d = Outage()
    with caplog.at_level(logging.WARNING, "carlatune.tuner"):
        _, summary = tune(tmp_path, d, trials=3, after="verify", outage=3.0)
    assert summary is not None and summary.restored
    # tried at 0, 0.5, 1.5 s into the outage, and at 3.5 s, once it is over
    lines = restores(tmp_path)
    assert [(r["attempt"], r["status"]) for r in lines] == [
        (1, "failed"), (2, "failed"), (3, "failed"), (4, "ok")]
    assert all("Connection refused" in str(r["error"]) for r in lines[:3])
    assert lines[-1]["verified"] is True and lines[-1]["not_put_back"] == []
    waits = [m for m in caplog.messages if "trying again in" in m]
    assert waits[1] == ("could not put back the values from before the run (connection to "
                        "tcp://127.0.0.1:5020 failed: Connection refused); trying again in "
                        "1 s, for 60 s more")
    assert [w.split("trying again in ")[1].split(" s,")[0] for w in waits] == ["0.5", "1", "2"]
    assert {c: d._latched[c] for c in OPERATOR} == OPERATOR


def test_past_the_restore_window_the_channels_not_put_back_are_named(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    text = LAG_PROFILE.replace("stop:", "safety:\n  restore_window: 2\nstop:")
    d = Outage()
    with caplog.at_level(logging.WARNING, "carlatune.tuner"):
        _, summary = tune(tmp_path, d, trials=3, after="verify", outage=100.0, text=text)
    assert summary is not None and not summary.restored
    # 0, 0.5, 1.5 and, the window's last half second, 2.0: then it is over
    lines = restores(tmp_path)
    assert [r["attempt"] for r in lines] == [1, 2, 3, 4]
    assert all(r["status"] == "failed" and r["verified"] is False for r in lines)
    assert lines[-1]["not_put_back"] == CHANNELS
    assert summary.not_put_back == CHANNELS
    assert summary.restore_failure is not None
    assert summary.restore_failure.startswith(
        "the values from before the run could not be put back on kp, setpoint, start "
        "within the 2 s restore window (4 attempts; last: connection to "
        "tcp://127.0.0.1:5020 failed: Connection refused)")
    waits = [m.split("trying again in ")[1] for m in caplog.messages if "trying again" in m]
    assert waits == ["0.5 s, for 2 s more", "1 s, for 1.5 s more", "0.5 s, for 0.5 s more"]


def test_a_restore_window_of_zero_is_one_try(tmp_path: Path) -> None:
    text = LAG_PROFILE.replace("stop:", "safety:\n  restore_window: 0\nstop:")
    _, summary = tune(tmp_path, Outage(), trials=2, after="verify", outage=100.0, text=text)
    assert summary is not None and not summary.restored
    assert [r["attempt"] for r in restores(tmp_path)] == [1]


def test_trials_failing_on_the_link_are_spread_over_a_short_outage(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    d = Outage()
    with caplog.at_level(logging.WARNING, "carlatune.tuner"):
        tuner, summary = tune(tmp_path, d, trials=8, after="learn 2", outage=1.2)
    assert summary is not None and summary.restored
    learn = tuner.learn_records()
    # trial 3 fails at once, trial 4 half a second later, trial 5 (1.5 s) runs: two
    # failures of max_failures 3, and the run goes on to its budget
    assert [r.status for r in learn] == ["ok", "ok", "failed", "failed", *["ok"] * 4]
    assert all("Connection refused" in str(r.error) for r in learn[2:4])
    waits = [m for m in caplog.messages if "the next trial in" in m]
    assert waits == ["the link to the machine failed (1 of 3 trials in a row); the next "
                     "trial in 0.5 s",
                     "the link to the machine failed (2 of 3 trials in a row); the next "
                     "trial in 1 s"]
    assert restores(tmp_path)[-1]["verified"] is True


def test_a_longer_outage_ends_the_run_and_the_restore_waits_it_out(tmp_path: Path) -> None:
    d = Outage()
    # failed trials at 0, 0.5 and 1.5 s: the run ends (exit 4); the restore tries at
    # 1.5, 2, 3 and 5 s, when the link is back
    with pytest.raises(DriverError, match="3 trials in a row failed") as err:
        tune(tmp_path, d, trials=20, after="learn 2", outage=4.5)
    assert type(err.value) is DriverError  # not a safety stop: the values are back
    lines = restores(tmp_path)
    assert [(r["attempt"], r["status"]) for r in lines] == [
        (1, "failed"), (2, "failed"), (3, "failed"), (4, "ok")]
    assert lines[-1]["verified"] is True
    assert {c: d._latched[c] for c in OPERATOR} == OPERATOR


def test_a_trial_failing_on_its_readings_is_not_waited_after(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    text = LAG_PROFILE.replace("baseline: 1.0", "baseline: 0.2")
    prof = parse_profile(text, source=Path("lag.yaml"))
    run_dir = RunDir.create(tmp_path / "run", prof.text, {})
    driver = SimDriver(LagPlant(fail_above=0.2), seed=5)
    with caplog.at_level(logging.WARNING, "carlatune.tuner"), run_dir, driver, \
            pytest.raises(DriverError, match="3 trials in a row failed"):
        Tuner(prof, driver, RandomSearch(prof.bounds, seed=1), run_dir, trials=30).tune()
    assert not [m for m in caplog.messages if "the next trial in" in m]


class Ramped(Outage):
    """The toy plant whose restore ramps kp in small steps; ``signals`` are sent to this
    process at the given writes of the restore (counted from its first)."""

    def __init__(self, at: dict[int, int]) -> None:
        super().__init__()
        self.at = at
        self.restoring = False
        #: the restore's writes, in order
        self.restore_writes: list[dict[str, float]] = []

    def _write(self, values: Mapping[str, float]) -> None:
        super()._write(values)
        if self.restoring:
            self.restore_writes.append(dict(values))
            signum = self.at.get(len(self.restore_writes))
            if signum is not None:
                os.kill(os.getpid(), signum)


RAMPED = LAG_PROFILE.replace("baseline: 1.0, unit", "baseline: 1.0, max_step: 0.01, unit")


def ramped_run(tmp_path: Path, d: Ramped, *, interrupt_after: int) -> None:
    """Tune; SIGTERM after the learning trial ``interrupt_after``: the restore starts."""
    prof = parse_profile(RAMPED, source=Path("lag.yaml"))

    def hook(rec: TrialRecord, tuner: Tuner) -> None:
        if rec.kind == "learn" and rec.trial == interrupt_after:
            d.restoring = True
            os.kill(os.getpid(), signal.SIGTERM)

    run_dir = RunDir.create(tmp_path / "run", prof.text, {})
    with run_dir, d:
        Tuner(prof, d, RandomSearch(prof.bounds, seed=2), run_dir, trials=50,
              progress=hook).tune()


def test_signals_during_the_restore_are_acknowledged_and_do_not_cut_it_short(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    d = Ramped({3: signal.SIGINT, 10: signal.SIGTERM, 20: signal.SIGHUP})
    with interrupting(), pytest.raises(Interrupted) as err:
        ramped_run(tmp_path, d, interrupt_after=2)
    assert err.value.signal_name == "SIGTERM"
    assert err.value.put_back == "yes, read back"
    stderr = capfd.readouterr().err
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        assert f"carlatune: {name} during the restore: finishing the restore first" in stderr
    # the ramp went on to the end: kp to the operator's 2.5 in steps of 0.01 at most, then
    # the set-point, and the start edge last
    kp = [w["kp"] for w in d.restore_writes if "kp" in w]
    assert len(kp) > 20 and kp[-1] == 2.5
    assert max(abs(b - a) for a, b in itertools.pairwise(kp)) <= 0.01 + 1e-9
    assert d.restore_writes[-2:] == [{"setpoint": 0.25}, {"start": 0.0}]
    last = restores(tmp_path)[-1]
    assert last["status"] == "ok" and last["verified"] is True and last["attempt"] == 1
    assert {c: d._latched[c] for c in OPERATOR} == OPERATOR


def test_outside_the_command_a_signal_during_the_restore_is_delivered_after_it(
        tmp_path: Path) -> None:
    """The tuner as a library: Python's own Ctrl-C handler, held back for the restore."""
    d = Ramped({5: signal.SIGINT})
    d.restoring = True  # a normal end's restore: the budget is one trial
    prof = parse_profile(RAMPED, source=Path("lag.yaml"))
    run_dir = RunDir.create(tmp_path / "run", prof.text, {})
    with run_dir, d, pytest.raises(KeyboardInterrupt):
        tuner = Tuner(prof, d, RandomSearch(prof.bounds, seed=2), run_dir, trials=1)
        d.restoring = False
        tuner.progress = lambda rec, t: setattr(d, "restoring", rec.kind == "verify")
        tuner.tune()
    last = read_journal(tmp_path / "run" / "journal.jsonl")[-1]
    assert last["kind"] == "restore" and last["status"] == "ok" and last["verified"] is True
    assert {c: d._latched[c] for c in OPERATOR} == OPERATOR
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


class CutShort(Outage):
    """Ctrl-C on the ``at``-th reading: mid-trial, its ramp done. ``readable``: False for a
    medium that cannot tell what kp holds (a CAN command), so the restore ramps from where
    the run knows it left kp, and kp goes back to the baseline."""

    def __init__(self, at: int, readable: bool) -> None:
        super().__init__()
        self.at, self.reads, self.readable = at, 0, readable
        if not readable:
            self._latched["kp"] = 1.0

    def reads_back(self, name: str) -> bool:
        return self.readable or name != "kp"

    def _read(self, names: Sequence[str]) -> Mapping[str, float]:
        self.reads += 1
        if self.reads == self.at:
            raise KeyboardInterrupt
        return super()._read(names)


@pytest.mark.parametrize("readable", [True, False])
@pytest.mark.parametrize("at", [5, 180, 333])
def test_a_trial_cut_short_is_ramped_back_from_where_it_got_to(
        tmp_path: Path, at: int, readable: bool) -> None:
    prof = parse_profile(RAMPED, source=Path("lag.yaml"))
    d = CutShort(at, readable)
    run_dir = RunDir.create(tmp_path / "run", prof.text, {})
    with run_dir, d, pytest.raises(KeyboardInterrupt):
        Tuner(prof, d, RandomSearch(prof.bounds, seed=2), run_dir, trials=20).tune()
    # from the machine's own kp to the baseline, the trials, and back: never a jump
    own = d.writes[0]["kp"] if not readable else OPERATOR["kp"]
    kp = [own] + [w["kp"] for w in d.writes if "kp" in w]
    assert max(abs(b - a) for a, b in itertools.pairwise(kp)) <= 0.01 + 1e-9
    assert kp[-1] == (2.5 if readable else 1.0)
    assert restores(tmp_path)[-1]["verified"] is (True if readable else None)
