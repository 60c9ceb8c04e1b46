"""A small plant for the field-bus tests: a first-order lag with the trial convention.

``y`` follows ``gain * u`` with time constant ``tau``; a rising edge of ``start`` begins an
episode from ``y = 0``; ``done`` becomes 1 after ``episode`` seconds; ``cost`` integrates
``|gain * u - y|`` over the episode. Run as a script it is the ``carlatune`` command line
with this plant registered, so tests can serve it in a separate process.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from pathlib import Path

from carlatune.drivers.base import Channel
from carlatune.drivers.sim.plant import PLANTS, Plant, register_plant

NAME = "toy-lag"


class ToyLag(Plant):
    name = NAME
    dt = 0.01

    def __init__(self, tau: float = 0.1, episode: float = 1.0) -> None:
        super().__init__()
        self.tau = tau
        self.episode = episode
        self.inputs = {
            "u": Channel("u", unit="V", low=-10.0, high=10.0),
            "gain": Channel("gain", low=0.0, high=5.0),
            "start": Channel("start", low=0.0, high=1.0),
        }
        self.outputs = {
            "y": Channel("y", unit="V", low=-60.0, high=60.0),
            "done": Channel("done", low=0.0, high=1.0),
            "cost": Channel("cost", low=0.0, high=1e6),
        }
        self._y = 0.0
        self._t = 0.0
        self._cost = 0.0
        self._start = 0.0

    def reset(self, *, seed: int | None = None) -> dict[str, float]:
        self._y = self._t = self._cost = self._start = 0.0
        return self._outputs()

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        start = inputs.get("start", 0.0)
        if start >= 0.5 > self._start:
            self._y = self._t = self._cost = 0.0
        self._start = start
        target = inputs.get("gain", 0.0) * inputs.get("u", 0.0)
        self._y += (target - self._y) * (1.0 - math.exp(-self.dt / self.tau))
        if self._t < self.episode:
            self._cost += abs(target - self._y) * self.dt
        self._t += self.dt
        return self._outputs()

    def _outputs(self) -> dict[str, float]:
        return {"y": self._y, "done": 1.0 if self._t >= self.episode else 0.0,
                "cost": self._cost}


def register() -> None:
    if NAME not in PLANTS:
        register_plant(NAME, f"{__name__}:ToyLag")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import toy_plant

    toy_plant.register()
    from carlatune.cli import main

    main(prog_name="carlatune")
