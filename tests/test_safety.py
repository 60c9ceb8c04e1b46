"""The safety mechanisms of the loop: ramps, envelopes, watchdog, restore with read-back."""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path

import pytest
from carlatune.drivers.base import Channel, Driver, ScaledClock, WallClock, machine_seconds
from carlatune.drivers.sim.driver import SimDriver

from carlatune.errors import DriverError, SafetyStop, UsageError
from carlatune.journal import Kind, Record, read_journal
from carlatune.profile import parse_profile
from carlatune.profile.model import Profile
from carlatune.rundir import RunDir
from carlatune.trial import run_trial
from carlatune.tuner import Tuner
from tests.toys import LAG_PROFILE, LagPlant, RandomSearch


class Recording(SimDriver):
    """A simulated plant that remembers every write, can lie on read-back, and can make
    each reading take a while on its clock."""

    def __init__(self, *, lie: bool = False, read_takes: float = 0.0,
                 holds: Mapping[str, float] | None = None) -> None:
        super().__init__(LagPlant(), seed=0)
        self.writes: list[dict[str, float]] = []
        self.lie, self.read_takes = lie, read_takes
        # the machine's own settings before the run (the operator's)
        self._latched.update(holds or {})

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
    d = Recording(holds={"kp": 3.2})
    tuner = run(tmp_path, text, d)
    kp = [3.2] + [w["kp"] for w in d.writes if "kp" in w]
    # from the machine's own value to the baseline, between trials, and back at the end
    assert max(abs(b - a) for a, b in itertools.pairwise(kp)) <= 0.5 + 1e-9
    assert 1.0 in kp[:6]
    # every trial still ran its own candidate
    assert [r.written["kp"] for r in tuner.records] == [
        r.candidate["kp"] for r in tuner.records]
    assert kp[-1] == 3.2


def test_envelope_aborts_the_trial_writes_the_abort_command_and_goes_on(tmp_path: Path) -> None:
    text = LAG_PROFILE.replace("  y: {}", "  y: {high: 0.9}").replace(
        "stop:", "safety:\n  abort_writes: {setpoint: 0.0}\nstop:")
    d = Recording()
    tuner = run(tmp_path, text, d, trials=12)
    aborted = [r for r in tuner.learn_records() if r.status == "aborted"]
    assert aborted and len(tuner.learn_records()) == 12
    assert all("rose above its envelope 0.9" in str(r.error) for r in aborted)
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
    """Under a time scale the watchdog's limit is machine time; the message gives both.
    (Readings of 1.9 s at 50 Hz fall behind the sampling's schedule: that limit is off
    here, tests/test_sample_lag.py tests it.)"""
    prof = parse_profile(LAG_PROFILE.replace(
        "stop:", "safety:\n  watchdog: 2\n  sample_lag: null\nstop:"), source=Path("lag.yaml"))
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


OPERATOR = {"kp": 2.5, "setpoint": 0.25, "start": 0.0}


def test_every_written_channel_is_put_back_at_its_value_from_before(tmp_path: Path) -> None:
    """Not the profile's baseline: what the machine held, on the tuned parameter, on the
    excitation's set-point and on the start edge, read back."""
    d = Recording(holds=OPERATOR)
    tuner = run(tmp_path, LAG_PROFILE, d, trials=3)
    journal = read_journal(tmp_path / "run" / "journal.jsonl")
    assert journal[0]["kind"] == "before" and journal[0]["values"] == [
        ["kp", 2.5], ["setpoint", 0.25], ["start", 0.0]]
    assert not d.writes[0] or d.writes[0] == {"kp": 1.0}  # nothing before the read
    assert journal[-1]["kind"] == "restore" and journal[-1]["verified"] is True
    assert {c: d._latched[c] for c in OPERATOR} == OPERATOR
    # the machine's gains first, then its set-point under them, the start edge last
    assert d.writes[-3:] == [{"kp": 2.5}, {"setpoint": 0.25}, {"start": 0.0}]
    assert tuner.summary_result.restored  # type: ignore[attr-defined]


class Interrupted(Recording):
    """Ctrl-C on the ``at``-th reading (mid-trial, the excitation's set-point on)."""

    def __init__(self, at: int, **kw: object) -> None:
        super().__init__(**kw)  # type: ignore[arg-type]
        self.at, self.reads = at, 0

    def _read(self, names: Sequence[str]) -> Mapping[str, float]:
        self.reads += 1
        if self.reads == self.at:
            assert self._latched["setpoint"] == 1.0
            raise KeyboardInterrupt
        return super()._read(names)


@pytest.mark.parametrize("at", [3, 170, 401])
def test_ctrl_c_mid_trial_puts_the_set_point_back(tmp_path: Path, at: int) -> None:
    d = Interrupted(at, holds=OPERATOR)
    with pytest.raises(KeyboardInterrupt):
        run(tmp_path, LAG_PROFILE, d, trials=20)
    assert {c: d._latched[c] for c in OPERATOR} == OPERATOR
    last = read_journal(tmp_path / "run" / "journal.jsonl")[-1]
    assert last["kind"] == "restore" and last["verified"] is True


def test_watchdog_stop_puts_the_set_point_back(tmp_path: Path) -> None:
    text = LAG_PROFILE.replace("stop:", "safety:\n  watchdog: 0.05\nstop:")
    d = Recording(read_takes=0.1, holds=OPERATOR)
    with pytest.raises(SafetyStop, match="watchdog"):
        run(tmp_path, text, d)
    assert {c: d._latched[c] for c in OPERATOR} == OPERATOR


def test_a_value_the_machine_could_not_be_given_back_is_refused_before_any_write(
        tmp_path: Path) -> None:
    d = Recording(holds={"setpoint": 12.0})  # outside the channel's [-10, 10]
    with pytest.raises(UsageError, match=r"trial\.excitation\[0\]\.write\.setpoint: the "
                                         r"machine holds setpoint = 12, outside the "
                                         r"channel's limits"):
        run(tmp_path, LAG_PROFILE, d)
    assert d.writes == []
    assert [r["kind"] for r in read_journal(tmp_path / "run" / "journal.jsonl")] == []


class Torn(Recording):
    """A medium that splits a set into one request per channel: the ``fail``-th set of
    several channels fails after its first channel went out."""

    def __init__(self, fail: int, **kw: object) -> None:
        super().__init__(**kw)  # type: ignore[arg-type]
        self.fail, self.sets = fail, 0

    def _write(self, values: Mapping[str, float]) -> None:
        self.sets += len(values) > 1
        if self.sets == self.fail and len(values) > 1:
            first = dict(list(values.items())[:1])
            super()._write(first)
            raise DriverError(f"no answer after writing {first}")
        super()._write(values)


TWO_GAINS = LAG_PROFILE.replace(
    '  kp: {low: 0.1, high: 20.0, baseline: 1.0, unit: "1"}',
    '  kp: {low: 0.1, high: 20.0, baseline: 1.0, unit: "1"}\n'
    '  sp: {low: -5.0, high: 5.0, baseline: 1.0, write: setpoint}').replace(
    "  excitation:\n    - {at: 0.0, write: {setpoint: 1.0}}\n", "")


def test_a_set_that_fails_part_way_is_put_back_whole_before_anything_runs(
        tmp_path: Path) -> None:
    d = Torn(fail=3, holds=OPERATOR)
    tuner = run(tmp_path, TWO_GAINS, d, trials=4)
    failed = [r for r in tuner.records if r.status == "failed"]
    assert len(failed) == 1 and "previous values were written back whole" in str(failed[0].error)
    i = d.writes.index({"kp": failed[0].written["kp"]})  # the torn set's first half
    before = tuner.records[failed[0].index - 1].written
    assert d.writes[i + 1] == before  # then the whole previous set, before anything else
    assert {c: d._latched[c] for c in OPERATOR} == OPERATOR


class CommandOnly(Recording):
    """A medium that cannot read back its set-point (a CAN command)."""

    def reads_back(self, name: str) -> bool:
        return name != "setpoint"

    def _read_back(self, names: Sequence[str]) -> Mapping[str, float]:
        assert "setpoint" not in names
        return super()._read_back(names)


def test_a_channel_that_cannot_be_read_needs_its_value_in_the_profile(tmp_path: Path) -> None:
    from carlatune.errors import ProfileError
    from carlatune.preflight import restorable

    prof = parse_profile(LAG_PROFILE, source=Path("lag.yaml"))
    with pytest.raises(ProfileError, match=r"channel 'setpoint' cannot be read back .* "
                                           r"safety.restore.setpoint") as err:
        restorable(prof, CommandOnly())
    assert str(err.value).startswith("lag.yaml:15: trial.excitation[0].write.setpoint: ")
    text = LAG_PROFILE.replace("stop:", "safety:\n  restore: {setpoint: 0.5}\nstop:")
    d = CommandOnly(holds=OPERATOR)
    tuner = run(tmp_path, text, d, trials=2)
    restorable(tuner.profile, d)
    assert d._latched["setpoint"] == 0.5 and d._latched["kp"] == 2.5
    last = read_journal(tmp_path / "run" / "journal.jsonl")[-1]
    assert last["status"] == "ok" and last["verified"] is None
    assert last["unverified"] == ["setpoint"]
    assert tuner.summary_result.unverified == ["setpoint"]  # type: ignore[attr-defined]


def test_a_signal_just_after_the_values_are_journaled_still_puts_them_back(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """From the moment what the machine holds is journaled, every way out puts it back:
    here Ctrl-C lands as the 'before' line is written, before any trial."""
    import carlatune.tuner as tuner_module

    real = tuner_module.append_record

    def append_then_interrupt(path: Path, record: Record) -> None:
        real(path, record)
        if record.kind == Kind.BEFORE:
            raise KeyboardInterrupt

    monkeypatch.setattr(tuner_module, "append_record", append_then_interrupt)
    d = Recording(holds=OPERATOR)
    with pytest.raises(KeyboardInterrupt):
        run(tmp_path, LAG_PROFILE, d)
    kinds = [r["kind"] for r in read_journal(tmp_path / "run" / "journal.jsonl")]
    assert kinds == ["before", "restore"]
    assert {c: d._latched[c] for c in OPERATOR} == OPERATOR


class Buggy(RandomSearch):
    """A learner with a bug that shows at its third ask."""

    def ask(self) -> dict[str, float]:
        if self.n >= 2:
            raise RuntimeError("a bug in the learner")
        return super().ask()


@pytest.mark.parametrize("lie", [False, True])
def test_a_bug_mid_run_still_puts_the_values_back_and_a_failed_put_back_outranks_it(
        tmp_path: Path, lie: bool) -> None:
    prof: Profile = parse_profile(LAG_PROFILE, source=Path("lag.yaml"))
    d = Recording(holds=OPERATOR, lie=lie)
    run_dir = RunDir.create(tmp_path / "run", prof.text, {})
    with run_dir, d:
        tuner = Tuner(prof, d, Buggy(prof.bounds, seed=2), run_dir, trials=6)
        if lie:  # the put-back does not read back: exit 5, naming the bug and the channels
            with pytest.raises(SafetyStop, match=r"RuntimeError: a bug in the learner; and "
                                                 r".*kp"):
                tuner.tune()
        else:  # put back: the bug itself ends the run (an internal error)
            with pytest.raises(RuntimeError, match="a bug in the learner"):
                tuner.tune()
    last = read_journal(tmp_path / "run" / "journal.jsonl")[-1]
    assert last["kind"] == "restore" and last["verified"] is (not lie)
