"""The safety mechanisms of the loop: ramps, envelopes, watchdog, restore with read-back."""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path

import pytest
from carlatune.drivers.base import Channel, Driver, WallClock
from carlatune.drivers.serve.clock import ScaledClock, machine_seconds
from carlatune.drivers.sim.driver import SimDriver

from carlatune.errors import SafetyStop
from carlatune.journal import read_journal
from carlatune.profile import parse_profile
from carlatune.profile.model import Profile
from carlatune.rundir import RunDir
from carlatune.trial import run_trial
from carlatune.tuner import Tuner
from tests.toys import LAG_PROFILE, LagPlant, RandomSearch


class Recording(SimDriver):
    """A simulated plant that remembers every write, can lie on read-back, and can make
    each reading take a while on its clock."""

    def __init__(self, *, lie: bool = False, read_takes: float = 0.0) -> None:
        super().__init__(LagPlant(), seed=0)
        self.writes: list[dict[str, float]] = []
        self.lie, self.read_takes = lie, read_takes

    def _write(self, values: Mapping[str, float]) -> None:
        self.writes.append(dict(values))
        super()._write(values)

    def _read(self, names: Sequence[str]) -> Mapping[str, float]:
        self.clock.sleep(self.read_takes)
        return super()._read(names)

    def _read_back(self, names: Sequence[str]) -> Mapping[str, float]:
        back = dict(super()._read_back(names))
        return {k: v + 1.0 for k, v in back.items()} if self.lie else back


def run(tmp_path: Path, text: str, driver: Recording, trials: int = 6) -> Tuner:
    prof: Profile = parse_profile(text, source=Path("lag.yaml"))
    run_dir = RunDir.create(tmp_path / "run", prof.text, {})
    with run_dir, driver:
        tuner = Tuner(prof, driver, RandomSearch(prof.bounds, seed=2), run_dir, trials=trials)
        tuner.summary_result = tuner.tune()  # type: ignore[attr-defined]
    return tuner


def test_max_step_turns_a_big_move_into_a_ramp(tmp_path: Path) -> None:
    text = LAG_PROFILE.replace("baseline: 1.0, unit", "baseline: 1.0, max_step: 0.5, unit")
    d = Recording()
    tuner = run(tmp_path, text, d)
    kp = [w["kp"] for w in d.writes if "kp" in w]
    assert max(abs(b - a) for a, b in itertools.pairwise(kp)) <= 0.5 + 1e-9
    # every trial still ran its own candidate
    assert [r["written"]["kp"] for r in tuner.records] == [
        r["candidate"]["kp"] for r in tuner.records]
    assert kp[-1] == 1.0  # ramped back to the baseline at the end


def test_envelope_aborts_the_trial_writes_the_abort_command_and_goes_on(tmp_path: Path) -> None:
    text = LAG_PROFILE.replace("  y: {}", "  y: {high: 0.9}").replace(
        "stop:", "safety:\n  abort_writes: {setpoint: 0.0}\nstop:")
    d = Recording()
    tuner = run(tmp_path, text, d, trials=12)
    aborted = [r for r in tuner.learn_records() if r["status"] == "aborted"]
    assert aborted and len(tuner.learn_records()) == 12
    assert all("rose above its envelope 0.9" in r["error"] for r in aborted)
    assert {"setpoint": 0.0} in d.writes


def test_on_abort_stop_ends_the_run_and_restores(tmp_path: Path) -> None:
    text = LAG_PROFILE.replace("  y: {}", "  y: {high: 0.9}").replace(
        "stop:", "safety:\n  on_abort: stop\nstop:")
    with pytest.raises(SafetyStop, match="aborted: signal 'y'"):
        run(tmp_path, text, Recording(), trials=50)
    last = read_journal(tmp_path / "run" / "journal.jsonl")[-1]
    assert last["kind"] == "restore" and last["status"] == "ok" and last["verified"] is True


def test_watchdog_stops_a_run_whose_readings_are_too_slow(tmp_path: Path) -> None:
    text = LAG_PROFILE.replace("stop:", "safety:\n  watchdog: 0.05\nstop:")
    with pytest.raises(SafetyStop, match=r"watchdog: a reading took 0\.1 s, longer than "
                                         r"the 0\.05 s the profile allows \(safety\.watchdog\)$"):
        run(tmp_path, text, Recording(read_takes=0.1))
    assert read_journal(tmp_path / "run" / "journal.jsonl")[-1]["kind"] == "restore"


class SlowLink(Driver):
    """A served machine at time scale 10 (its clock a ScaledClock on a counted wall clock)
    whose every reading takes ``read_takes`` wall seconds."""

    def __init__(self, read_takes: float) -> None:
        self.wall = 100.0
        self.read_takes = read_takes
        super().__init__({n: Channel(n) for n in ("kp", "setpoint", "start")},
                         {n: Channel(n) for n in ("y", "done")},
                         clock=ScaledClock(10.0, monotonic=lambda: self.wall,
                                           sleeper=self._wait))

    def _wait(self, wall_seconds: float) -> None:
        self.wall += wall_seconds

    def _open(self) -> None: ...

    def _close(self) -> None: ...

    def _write(self, values: Mapping[str, float]) -> None: ...

    def _read(self, names: Sequence[str]) -> Mapping[str, float]:
        self.wall += self.read_takes
        return {n: 0.0 for n in names}


def test_the_watchdog_says_which_clock_it_measured_on() -> None:
    """Under a time scale the watchdog's limit is machine time; the message gives both."""
    prof = parse_profile(LAG_PROFILE.replace("stop:", "safety:\n  watchdog: 2\nstop:"),
                         source=Path("lag.yaml"))
    with SlowLink(read_takes=0.391) as d, pytest.raises(SafetyStop) as stop:
        run_trial(d, prof, {"kp": 1.0})
    assert str(stop.value) == (
        "watchdog: a reading took 3.91 s of machine time (time scale 10: 0.391 s of wall "
        "time), longer than the 2 s the profile allows (safety.watchdog)")
    with SlowLink(read_takes=0.19) as d:  # 1.9 s of machine time: within the limit
        assert run_trial(d, prof, {"kp": 1.0}).status == "ok"
    # on an unscaled clock a time is just seconds
    assert machine_seconds(WallClock(), 3.91) == "3.91 s"
    assert machine_seconds(ScaledClock(1.0), 3.91) == "3.91 s"


def test_a_restore_that_does_not_read_back_is_reported(tmp_path: Path) -> None:
    tuner = run(tmp_path, LAG_PROFILE, Recording(lie=True), trials=2)
    last = read_journal(tmp_path / "run" / "journal.jsonl")[-1]
    assert last["status"] == "failed" and last["verified"] is False
    assert "read back kp = 2 (wrote 1)" in last["error"]
    assert tuner.summary_result.restored is False  # type: ignore[attr-defined]
