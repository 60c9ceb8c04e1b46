"""``SimDriver``: a simulated plant behind the driver interface, in virtual time.

The loop never knows it is talking to a simulation: it writes inputs, reads outputs and
sleeps on the driver's clock. Here sleeping advances the plant, so a trial of minutes of
machine time runs in milliseconds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from carlatune.drivers.base import Driver
from carlatune.drivers.sim.latch import InputLatch
from carlatune.drivers.sim.plant import Plant, make_plant

from carlatune.errors import UsageError
from carlatune.names import suggest


class VirtualClock:
    """Simulated time: ``sleep`` steps the plant in whole ``dt`` steps (remainders carry over)."""

    def __init__(self, driver: SimDriver) -> None:
        self._driver = driver
        self._t = 0.0
        self._debt = 0.0

    def now(self) -> float:
        return self._t

    def sleep(self, seconds: float) -> None:
        if seconds <= 0:
            return
        dt = self._driver.plant.dt
        self._debt += seconds
        # a small tolerance so that sleep(0.1) with dt=0.01 is 10 steps, not 9
        n = int(self._debt / dt + 1e-9)
        for _ in range(n):
            self._driver._advance()
        self._debt -= n * dt
        self._t += n * dt

    def step_once(self, inputs: Mapping[str, float]) -> None:
        """One plant step now on ``inputs`` (time moves by ``dt``); see
        :meth:`SimDriver._write`."""
        self._driver._last = self._driver.plant.step(inputs)
        self._t += self._driver.plant.dt
        self._debt = max(0.0, self._debt - self._driver.plant.dt)


class SimDriver(Driver):
    kind = "sim"

    def __init__(self, plant: Plant, *, seed: int | None = None) -> None:
        self.plant = plant
        self.seed = seed
        super().__init__(plant.inputs, plant.outputs, clock=None)
        self.clock = VirtualClock(self)
        self.latch = InputLatch(plant.inputs, plant.defaults())
        self._last: dict[str, float] = {}

    @classmethod
    def from_config(cls, config: Mapping[str, Any], *, base_dir: Path,
                    seed: int | None = None) -> SimDriver:
        """``driver: {sim: {plant: NAME, options: {...}}}``."""
        unknown = set(config) - {"plant", "options"}
        for key in sorted(unknown):
            raise UsageError(f"driver.sim: unknown key {key!r}{suggest(key, ['plant', 'options'])}")
        plant = config.get("plant")
        if not isinstance(plant, str):
            raise UsageError("driver.sim.plant: a plant name is required")
        options = config.get("options") or {}
        if not isinstance(options, Mapping):
            raise UsageError("driver.sim.options: must be a mapping")
        return cls(make_plant(plant, **dict(options)), seed=seed)

    def _open(self) -> None:
        self._last = self.plant.reset(seed=self.seed)

    def _close(self) -> None:
        pass

    @property
    def _latched(self) -> dict[str, float]:
        """The inputs the plant steps on next (what the machine holds)."""
        return self.latch.values

    def _write(self, values: Mapping[str, float]) -> None:
        # a value replaced before the plant stepped on it (a start pulse shorter than dt):
        # one step on the inputs as they were, so the plant sees it (drivers/sim/latch.py)
        before = self.latch.write(values)
        if before is not None:
            assert isinstance(self.clock, VirtualClock)
            self.clock.step_once(before)

    def _read(self, names: Sequence[str]) -> Mapping[str, float]:
        return {name: self._last[name] for name in names}

    def reads_back(self, name: str) -> bool:
        return name in self.inputs

    def _read_back(self, names: Sequence[str]) -> Mapping[str, float]:
        return {name: self._latched[name] for name in names}

    def _advance(self) -> None:
        self._last = self.plant.step(self.latch.values)
        self.latch.stepped()
