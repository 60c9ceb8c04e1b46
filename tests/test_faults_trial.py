"""A machine whose readings lag (a bus's latency): the previous trial's ``done`` flag, still
reported after the start edge, must not end the new trial; and a trial whose drop of the
start edge is lost with the link: the next trial's edge must still be one. Virtual time,
no sleeps."""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path

import pytest
from carlatune.drivers.base import Driver
from carlatune.drivers.sim.driver import SimDriver
from carlatune.drivers.sim.plant import make_plant

from carlatune.errors import DriverTimeout
from carlatune.journal import Status
from carlatune.profile import parse_profile
from carlatune.rundir import RunDir
from carlatune.trial import OK, run_trial
from carlatune.tuner import Tuner
from tests.toys import LAG_PROFILE, RandomSearch


class LaggingDriver(Driver):
    """A simulated plant whose readings arrive ``lag`` reads late, as over a slow bus."""

    kind = "lagging"

    def __init__(self, lag: int, frozen: bool = False) -> None:
        self.sim = SimDriver(make_plant("toy-lag"), seed=0)
        super().__init__(self.sim.inputs, self.sim.outputs, clock=self.sim.clock)
        self.lag = lag
        self.frozen = frozen  # a machine that ignores start edges: readings never change
        self.queue: deque[dict[str, float]] = deque()
        #: which ``start = 0`` writes (1: the first) are lost with the link, as in a stall:
        #: the request never reaches the machine, and no answer comes back
        self.lose: set[int] = set()
        self.drops = 0

    def _open(self) -> None:
        self.sim.open()

    def _close(self) -> None:
        self.sim.close()

    def _write(self, values: Mapping[str, float]) -> None:
        if values.get("start") == 0.0:
            self.drops += 1
            if self.drops in self.lose:
                raise DriverTimeout("writing 0 to 'start': no answer within 0.2 s")
        if not self.frozen:
            self.sim.write(values)

    def reads_back(self, name: str) -> bool:
        return self.sim.reads_back(name)

    def _read_back(self, names: Sequence[str]) -> Mapping[str, float] | None:
        return self.sim.read_back(names)

    def _read(self, names: Sequence[str]) -> Mapping[str, float]:
        self.queue.append(self.sim.read(list(self.sim.outputs)))
        while len(self.queue) > self.lag + 1:
            self.queue.popleft()
        return {n: self.queue[0][n] for n in names}


@pytest.mark.parametrize("lag", [0, 1, 3])
def test_a_stale_done_flag_does_not_end_the_next_trial(tmp_path: Path, lag: int) -> None:
    profile = parse_profile(LAG_PROFILE, source=tmp_path / "lag.yaml")
    with LaggingDriver(lag) as d:
        first = run_trial(d, profile, {"kp": 1.0})
        second = run_trial(d, profile, {"kp": 1.0}, {"kp": 1.0})
    for result in (first, second):
        assert result.status == OK
        # the toy plant's episode lasts 2 s: done is seen then, `lag` samples late
        assert result.duration == pytest.approx(2.0 + lag / 50, abs=0.03)
        assert result.signals["done"][-1] == 1.0
        # a fresh episode was recorded: the flag was seen clear, the lag rose from rest
        assert 0.0 in result.signals["done"]
        assert result.signals["y"][lag + 1] < 0.2 < result.signals["y"][-1]


@pytest.mark.parametrize("dropped_first", [True, False])
def test_a_start_drop_lost_with_the_link_is_made_good_before_the_next_edge(
        tmp_path: Path, dropped_first: bool) -> None:
    """The first trial's start = 0 never reaches the machine, which holds start = 1 after
    it: start = 1 written again is no rising edge, and the machine shows the last trial's
    end. Told so (``start_high``), the next trial drops the start first."""
    profile = parse_profile(LAG_PROFILE, source=tmp_path / "lag.yaml")
    with LaggingDriver(0) as d:
        d.lose = {1}
        first = run_trial(d, profile, {"kp": 1.0})
        assert d.sim.plant.last_start == 1.0  # what the machine holds
        second = run_trial(d, profile, {"kp": 1.0}, {"kp": 1.0},
                           start_high=first.start_high and dropped_first)
    assert d.drops == 2 + dropped_first  # lost; dropped first; dropped at the end
    assert first.status == Status.FAILED and first.link_failed and first.start_high
    assert "writing 0 to 'start'" in (first.error or "")
    if dropped_first:
        assert second.status == OK and not second.start_high
        assert 0.0 in second.signals["done"]  # a fresh episode: the edge was one
    else:  # the machine's own behaviour, which the drop is for
        assert second.status == Status.FAILED
        assert "never seen clear" in (second.error or "")


def test_the_loop_tells_the_next_trial_its_start_drop_was_lost(tmp_path: Path) -> None:
    """Over a run: the learning trial whose drop was lost fails on the link; every other
    trial is ok (without the drop first, the one after it would fail too)."""
    profile = parse_profile(LAG_PROFILE, source=tmp_path / "lag.yaml")
    driver = LaggingDriver(0)
    run = RunDir.create(tmp_path / "run", profile.text, {})
    with run, driver:
        tuner = Tuner(profile, driver, RandomSearch(profile.bounds, seed=1), run, trials=4)
        tuner.outage_clock = driver.clock  # the wait after a link failure: virtual
        driver.lose = {2}  # the baseline's drop goes through, the first learning trial's not
        tuner.tune()
    statuses = [(r.kind, r.status) for r in tuner.records]
    assert statuses == [("baseline", OK), ("learn", Status.FAILED), ("learn", OK),
                        ("learn", OK), ("learn", OK), ("verify", OK)], statuses


def test_an_end_flag_that_never_clears_runs_the_whole_duration(tmp_path: Path) -> None:
    profile = parse_profile(LAG_PROFILE, source=tmp_path / "lag.yaml")
    with LaggingDriver(0) as d:
        run_trial(d, profile, {"kp": 1.0})  # leaves done = 1
        d.frozen = True
        result = run_trial(d, profile, {"kp": 1.0}, {"kp": 1.0})
    assert result.duration == pytest.approx(3.0, abs=0.03)
    assert set(result.signals["done"]) == {1.0}


def test_a_trial_whose_end_flag_never_clears_fails() -> None:
    """A machine that misses the start edge keeps reporting the previous trial's done
    flag: scoring that recording would credit this candidate with the last one's result."""
    from pathlib import Path

    from carlatune.drivers.sim.driver import SimDriver

    from carlatune.profile import parse_profile
    from carlatune.trial import run_trial
    from tests.toys import LAG_PROFILE, LagPlant

    # `start` is not the plant's edge here: the plant's done flag stays set after trial 1
    prof = parse_profile(LAG_PROFILE.replace("trial:\n", "trial:\n  start: setpoint\n"),
                         source=Path("lag.yaml"))
    with SimDriver(LagPlant(), seed=0) as d:
        d.write({"start": 1.0})
        d.clock.sleep(2.5)  # the plant's own trial ends: done = 1 from now on
        res = run_trial(d, prof, {"kp": 2.0})
    assert res.status == "failed"
    assert "never seen clear" in (res.error or "")
