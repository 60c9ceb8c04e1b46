from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import pytest
from carlatune.drivers.base import Channel, Driver
from carlatune.drivers.registry import driver_class

from carlatune.errors import DriverError, UsageError


class Echo(Driver):
    kind = "echo"

    def __init__(self) -> None:
        super().__init__({"kp": Channel("kp", low=0.0, high=10.0)},
                         {"y": Channel("y"), "bad": Channel("bad")})
        self.opened = 0
        self.sent: list[dict[str, float]] = []

    def _open(self) -> None:
        self.opened += 1

    def _close(self) -> None:
        pass

    def _write(self, values: Mapping[str, float]) -> None:
        self.sent.append(dict(values))

    def _read(self, names: Sequence[str]) -> Mapping[str, float]:
        return {n: (math.nan if n == "bad" else 1.5) for n in names}


def test_open_is_idempotent_and_context_managed() -> None:
    d = Echo()
    with d:
        d.open()
        assert d.is_open
    assert not d.is_open and d.opened == 1
    d.close()


def test_write_refuses_bad_values_before_sending() -> None:
    with Echo() as d:
        with pytest.raises(UsageError, match="did you mean 'kp'"):
            d.write({"kpp": 1.0})
        with pytest.raises(UsageError, match="outside"):
            d.write({"kp": 11.0})
        with pytest.raises(UsageError, match="non-finite"):
            d.write({"kp": math.inf})
        assert d.sent == []
        d.write({"kp": 2})
        assert d.sent == [{"kp": 2.0}]


def test_read_names_a_nonfinite_channel() -> None:
    with Echo() as d:
        assert d.read(["y"]) == {"y": 1.5}
        with pytest.raises(DriverError, match="'bad'"):
            d.read()


def test_closed_driver_refuses_io() -> None:
    with pytest.raises(DriverError, match="not open"):
        Echo().read()


def test_registry_suggests_on_typo() -> None:
    assert driver_class("sim").kind == "sim"
    with pytest.raises(UsageError, match="did you mean 'sim'"):
        driver_class("simm")


def test_sim_driver_never_loses_a_pulse_shorter_than_a_step() -> None:
    from carlatune.drivers.sim.driver import SimDriver

    from tests.toys import LagPlant

    plant = LagPlant()
    plant.dt = 0.2  # a slow plant: the loop's pulses are far shorter than its step
    with SimDriver(plant, seed=0) as d:
        d.write({"setpoint": 1.0, "kp": 1.0, "start": 1.0})
        d.clock.sleep(1.0)
        y_before = d.read(["y"])["y"]
        d.write({"start": 0.0})
        d.clock.sleep(0.01)  # shorter than dt: the plant has not stepped
        d.write({"start": 1.0})  # the plant must still see the falling edge first
        d.clock.sleep(0.2)
        assert d.read(["y"])["y"] < y_before  # the rising edge reset y to 0
