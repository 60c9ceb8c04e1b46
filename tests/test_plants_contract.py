"""Every registered plant passes the plant contract; the checker itself catches breaches."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest
from carlatune.drivers.base import Channel
from carlatune.drivers.sim.check import PlantContractError, check_plant
from carlatune.drivers.sim.driver import SimDriver
from carlatune.drivers.sim.linear_motor import LinearMotor
from carlatune.drivers.sim.plant import builtin_plants, make_plant
from carlatune.drivers.sim.process import Process

from carlatune.errors import UsageError

NAMES = builtin_plants()
STOCHASTIC = ["linear-motor", "tractor", "wire-winder", "reservoirs"]


def test_registry_names_every_machine() -> None:
    assert set(NAMES) == {"linear-motor", "tractor", "wire-winder", "reservoirs",
                           "double-integrator", "dc-motor", "fopdt-pid", "process"}


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("seed", [0, 3])
def test_plant_passes_the_contract(name: str, seed: int) -> None:
    plant = make_plant(name)
    assert plant.name == name
    check_plant(plant, seed=seed, steps=1500)


def test_round_flange_winder_passes_the_contract() -> None:
    check_plant(make_plant("wire-winder", flange="round"), seed=1, steps=1500)


@pytest.mark.parametrize("options", [
    {"model": "sopdt", "T1": 5.0, "T2": 1.0, "L": 0.53, "noise": 0.5, "form": "series"},
    {"model": "integrating", "K": 0.1, "L": 1.0, "T": 2.0, "form": "ideal",
     "derivative": "error", "limits": {"pv": [0.0, 100.0]}},
    {"channels": {"kp": "P_GAIN", "pv": "level", "sp_active": "wsp"}},
])
def test_process_plant_passes_the_contract_under_its_options(options: dict[str, Any]
                                                             ) -> None:
    check_plant(make_plant("process", **options), seed=2, steps=1500)


def _driver_rollout(name: str, seed: int) -> list[dict[str, float]]:
    driver = SimDriver.from_config({"plant": name}, base_dir=Path("."), seed=seed)
    plant = driver.plant
    trace = []
    with driver:
        params = {k: v for k, v in plant.defaults().items() if k != "start"}
        # a plant that runs continuously (no start edge) is watched as long per candidate
        span = plant.trial_time if math.isfinite(plant.trial_time) else 20.0
        for trial in range(3):
            # a different candidate per trial, inside the limits
            candidate = {k: ch.low + (ch.high - ch.low) * (0.3 + 0.2 * trial)
                         for k, ch in plant.inputs.items() if k in params}
            driver.write(candidate)
            if "start" in plant.inputs:
                driver.write({"start": 1.0})
            for _ in range(40):
                driver.clock.sleep(span / 40)
                trace.append(driver.read())
            if "start" in plant.inputs:
                driver.write({"start": 0.0})
            driver.clock.sleep(plant.dt)
    return trace


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_rollout_through_the_driver(name: str) -> None:
    assert _driver_rollout(name, 11) == _driver_rollout(name, 11)


@pytest.mark.parametrize("name", STOCHASTIC)
def test_another_seed_another_rollout(name: str) -> None:
    assert _driver_rollout(name, 11) != _driver_rollout(name, 12)


def test_process_noise_follows_the_seed_through_the_driver() -> None:
    def rollout(seed: int) -> list[dict[str, float]]:
        driver = SimDriver(make_plant("process", noise=0.3), seed=seed)
        with driver:
            driver.write({"sp": 60.0})
            out = []
            for _ in range(50):
                driver.clock.sleep(0.2)
                out.append(driver.read())
        return out

    assert rollout(5) == rollout(5) != rollout(6)


def test_unknown_option_is_one_clear_error() -> None:
    with pytest.raises(UsageError, match=r"plant 'tractor'.*frobnicate"):
        make_plant("tractor", frobnicate=1)


@pytest.mark.parametrize(("name", "options", "culprit"), [
    ("linear-motor", {"mass": -1.0}, "mass"),
    ("tractor", {"slip": 0.0}, "slip"),
    ("wire-winder", {"flange": "square"}, "flange"),
    ("reservoirs", {"horizon": 0}, "horizon"),
    ("reservoirs", {"price_levels": "heads"}, "price_levels"),
    ("reservoirs", {"uphill": "no"}, "uphill"),
    ("reservoirs", {"transfer_scale": -1.0}, "transfer_scale"),
    ("double-integrator", {"penalty": -5.0}, "penalty"),
    ("fopdt-pid", {"time_constant": 0.0}, "time_constant"),
    ("process", {"model": "sopdt", "T": 3.0}, "T is not a parameter of sopdt"),
    ("process", {"limits": {"kp": [5, 1]}}, "limits.kp"),
])
def test_bad_option_value_names_the_option(name: str, options: dict[str, float],
                                           culprit: str) -> None:
    with pytest.raises(UsageError, match=culprit):
        make_plant(name, **options)


class _OutOfRange(LinearMotor):
    """A motor that reports speeds its channel forbids."""

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        out = super().step(inputs)
        out["velocity"] = 1e6
        return out


class _Forgetful(LinearMotor):
    """A motor whose reset forgets an output."""

    def reset(self, *, seed: int | None = None) -> dict[str, float]:
        out = super().reset(seed=seed)
        out.pop("sensor")
        return out


class _Unseeded(LinearMotor):
    """A motor whose friction ignores the seed."""

    counter = 0

    def reset(self, *, seed: int | None = None) -> dict[str, float]:
        _Unseeded.counter += 1
        return super().reset(seed=_Unseeded.counter)


class _LevelStart(LinearMotor):
    """A motor that begins a stroke whenever start is high, not on its edge."""

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        if inputs.get("start", 0.0) >= 0.5 and self._t >= self.window:
            self._edge.reset()
        return super().step(inputs)


class _NoDone(LinearMotor):
    def __init__(self) -> None:
        super().__init__()
        self.outputs.pop("done")


class _BadChannel(LinearMotor):
    def __init__(self) -> None:
        super().__init__()
        self.outputs["position"] = Channel("pos", "m", 0.0, 1.0)


class _StaleReadBack(Process):
    """A drive whose set-point register reads back the value it started with."""

    def _outputs(self) -> dict[str, float]:
        out = super()._outputs()
        out["sp"] = self.setpoint
        return out


class _HalfProtocol(Process):
    """A continuous plant with a done output but no start input."""

    def __init__(self) -> None:
        super().__init__()
        self.outputs["done"] = Channel("done", "", 0.0, 1.0)


def test_checker_catches_a_broken_continuous_plant() -> None:
    with pytest.raises(PlantContractError, match=r"output 'sp' = 50\.0 does not read back"):
        check_plant(_StaleReadBack())
    with pytest.raises(PlantContractError, match="needs a 'start' input"):
        check_plant(_HalfProtocol())


@pytest.mark.parametrize(("broken", "message"), [
    (_OutOfRange, "velocity"),
    (_Forgetful, "missing \\['sensor'\\]"),
    (_Unseeded, "not deterministic"),
    (_LevelStart, "edge, not level"),
    (_NoDone, "'done' output"),
    (_BadChannel, "'position' is not a Channel named 'position'"),
])
def test_checker_catches_a_broken_plant(broken: type[LinearMotor], message: str) -> None:
    with pytest.raises(PlantContractError, match=message):
        check_plant(broken())
