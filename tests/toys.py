"""Small, fully known test doubles: a first-order plant under P control and a seeded
random-search learner. They exercise the loop's mechanism without the thesis's models."""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from carlatune.drivers.base import Channel
from carlatune.drivers.sim.plant import Plant

from carlatune.learners.base import Candidate, Learner


class LagPlant(Plant):
    """y' = (u - y) / tau with u = kp * (setpoint - y) + bias; a rising edge of ``start``
    resets y to 0 (a set-point step from rest). ``noise`` adds seeded measurement noise."""

    name = "toy-lag"
    dt = 0.01

    def __init__(self, *, tau: float = 0.5, noise: float = 0.0, fail_above: float = math.inf
                 ) -> None:
        super().__init__()
        self.tau, self.noise, self.fail_above = tau, noise, fail_above
        self.inputs = {"kp": Channel("kp", low=0.0, high=20.0),
                       "setpoint": Channel("setpoint", low=-10, high=10),
                       "start": Channel("start", low=0, high=1)}
        self.outputs = {"y": Channel("y"), "done": Channel("done", low=0, high=1),
                        "t": Channel("t", unit="s")}
        self.rng = np.random.default_rng(0)
        self.y = 0.0
        self.t = 0.0
        self.last_start = 0.0

    def reset(self, *, seed: int | None = None) -> dict[str, float]:
        self.rng = np.random.default_rng(seed)
        self.y, self.t, self.last_start = 0.0, 0.0, 0.0
        return self._outputs()

    def _outputs(self) -> dict[str, float]:
        meas = self.y + (self.noise * float(self.rng.standard_normal()) if self.noise else 0.0)
        if meas > self.fail_above:
            meas = math.nan
        return {"y": meas, "done": 1.0 if self.t >= 2.0 else 0.0, "t": self.t}

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        if inputs["start"] >= 0.5 > self.last_start:
            self.y, self.t = 0.0, 0.0
        self.last_start = inputs["start"]
        u = inputs["kp"] * (inputs["setpoint"] - self.y)
        self.y += self.dt * (u - self.y) / self.tau
        self.t += self.dt
        return self._outputs()


#: environment variable of :class:`HeldLagPlant`
HOLD = "CARLATUNE_TEST_HOLD"


class HeldLagPlant(LagPlant):
    """LagPlant that stops its process dead at a chosen instant, for the kill tests: with
    ``CARLATUNE_TEST_HOLD='{"journal": J, "lines": N, "steps": K, "flag": F}'`` (JSON), the
    K-th plant step taken once journal J has N lines writes file F and then blocks, to be
    killed there. The instant is fixed by the run's seed, not by how fast the machine is:
    no kill lands too late on a fast machine or too early on a slow one."""

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        hold = json.loads(os.environ[HOLD])
        self.hold_journal = Path(hold["journal"])
        self.hold_lines, self.hold_steps = int(hold["lines"]), int(hold["steps"])
        self.hold_flag = Path(hold["flag"])
        self.journal_size = -1
        self.journal_lines = 0
        self.steps_after = 0

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        size = self.hold_journal.stat().st_size if self.hold_journal.exists() else 0
        if size and size != self.journal_size:  # count the lines only when it grew
            self.journal_size = size
            self.journal_lines = self.hold_journal.read_bytes().count(b"\n")
        if self.journal_lines >= self.hold_lines:
            self.steps_after += 1
            if self.steps_after == self.hold_steps:
                part = self.hold_flag.with_name(self.hold_flag.name + ".part")
                part.write_text(f"{self.journal_lines}\n")
                part.replace(self.hold_flag)  # whole, or not there
                time.sleep(300)  # the test kills the process long before
                os._exit(3)  # an orphan of a failed test does not linger
        return super().step(inputs)


class RandomSearch(Learner):
    """Uniform proposals; recommends the best candidate told so far."""

    kind = "random-search"

    def __init__(self, bounds: Mapping[str, tuple[float, float]], *, seed: int = 0) -> None:
        self.bounds = {k: (float(a), float(b)) for k, (a, b) in bounds.items()}
        self.rng = np.random.default_rng(seed)
        self.best: tuple[float, Candidate] | None = None
        self.n = 0

    def ask(self) -> Candidate:
        return {k: float(self.rng.uniform(a, b)) for k, (a, b) in self.bounds.items()}

    def tell(self, candidate: Mapping[str, float], reward: float) -> None:
        assert math.isfinite(reward)
        self.n += 1
        if self.best is None or reward > self.best[0]:
            self.best = (reward, dict(candidate))

    def tell_failed(self, candidate: Mapping[str, float]) -> None:
        self.n += 1

    def recommend(self) -> Candidate:
        if self.best is None:
            return {k: (a + b) / 2 for k, (a, b) in self.bounds.items()}
        return dict(self.best[1])

    def convergence(self) -> float:
        return min(1.0, self.n / 50)

    def state_dict(self) -> dict[str, Any]:
        # a list keeps the parameters' order through JSON written with sorted keys
        return {"bounds": [[k, a, b] for k, (a, b) in self.bounds.items()],
                "rng": self.rng.bit_generator.state, "n": self.n, "best": self.best}

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> RandomSearch:
        new = cls({k: (a, b) for k, a, b in state["bounds"]})
        new.rng.bit_generator.state = state["rng"]
        new.n = state["n"]
        new.best = (state["best"][0], dict(state["best"][1])) if state["best"] else None
        return new


LAG_PROFILE = """\
name: toy-lag
description: a set-point step on a first-order lag, tuned for IAE
driver:
  sim:
    plant: toy-lag
parameters:
  kp: {low: 0.1, high: 20.0, baseline: 1.0, unit: "1"}
signals:
  y: {}
  done: {}
trial:
  duration: 3.0
  sample_rate: 50
  excitation:
    - {at: 0.0, write: {setpoint: 1.0}}
  end_when:
    - {signal: done, above: 0.5}
reward:
  terms:
    - {metric: iae, signal: y, setpoint: 1.0, weight: -1.0}
stop:
  trials: 20
seed: 3
"""
