"""A start pulse (1 then 0, or 0 then 1) that lands between two of the plant's steps must
still be seen by the plant, as a PLC scanning its inputs would have seen it: one rule
(drivers/sim/latch.py), the same test against each host of a plant (the simulated driver,
the served Modbus device, the served CAN node). Driven directly, no sockets, no sleeps."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Mapping

import cantools
import pytest
import yaml
from carlatune.drivers.base import Channel
from carlatune.drivers.can.bus import BusConfig
from carlatune.drivers.can.dbc import CanLayout
from carlatune.drivers.modbus.mapfile import parse_modbus_map
from carlatune.drivers.serve import maps
from carlatune.drivers.serve.can import CanPlantServer
from carlatune.drivers.serve.modbus import ModbusPlantDevice
from carlatune.drivers.sim.driver import SimDriver
from carlatune.drivers.sim.latch import InputLatch

from tests.toy_plant import NAME, ToyLag


class Recording(ToyLag):
    """The toy lag, keeping every input state it stepped on."""

    def __init__(self) -> None:
        super().__init__()
        self.stepped: list[dict[str, float]] = []

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        self.stepped.append(dict(inputs))
        return super().step(inputs)


class Host:
    """A plant's host as the test drives it: ``write`` one value as a client would, ``scan``
    as the host's stepping would when its next step is due (here: owed steps only)."""

    def __init__(self, plant: Recording, write: Callable[[str, float], None],
                 scan: Callable[[], None]) -> None:
        self.plant, self.write, self.scan = plant, write, scan


def sim_host() -> Host:
    plant = Recording()
    driver = SimDriver(plant)
    driver.open()
    return Host(plant, lambda name, value: driver.write({name: value}), lambda: None)


def modbus_host() -> Host:
    plant = Recording()
    mmap = parse_modbus_map(yaml.safe_load(maps.modbus_map_text(NAME, plant)), "toy")
    device = ModbusPlantDevice(plant, mmap)
    holding = [0] * 6  # u, gain, start: float32 each, from address 0

    def write(name: str, value: float) -> None:
        """One write request as the server runs it: the device's check, then the store."""
        reg = device.registers[name]
        words = reg.encode(value)
        assert asyncio.run(device._action(16, 0, reg.address, reg.size, holding, words)) is None
        holding[reg.address:reg.address + reg.size] = words

    return Host(plant, write, lambda: device.step(0))


def can_host() -> Host:
    plant = Recording()
    db = cantools.database.load_string(maps.dbc_text(NAME, plant), "dbc")
    layout = CanLayout.build(db, maps.command_frames(plant), "commands")
    server = CanPlantServer(plant, layout, BusConfig("virtual", "unused"))
    return Host(plant, lambda name, value: server.receive({name: value}),
                lambda: server.step(0))


HOSTS = {"sim": sim_host, "modbus": modbus_host, "can": can_host}


@pytest.mark.parametrize("host", HOSTS)
def test_a_pulse_between_steps_is_stepped_on(host: str) -> None:
    h = HOSTS[host]()
    h.write("u", 1.0)
    h.write("gain", 2.0)
    h.write("start", 1.0)
    h.scan()
    assert h.plant.stepped == []  # nothing replaced yet: the next step will see it all
    h.write("start", 0.0)  # before any step: the 1 would vanish
    h.scan()
    assert h.plant.stepped == [{"u": 1.0, "gain": 2.0, "start": 1.0}]
    assert h.plant._start == 1.0  # the plant saw the rising edge


@pytest.mark.parametrize("host", HOSTS)
def test_rewriting_the_same_value_costs_no_step(host: str) -> None:
    h = HOSTS[host]()
    for name, value in (("gain", 2.0), ("gain", 2.0), ("u", 1.0), ("u", 1.0)):
        h.write(name, value)
    h.scan()
    assert h.plant.stepped == []


def test_the_latch_clamps_and_keeps_the_last_good_value() -> None:
    latch = InputLatch({"u": Channel("u", low=-1.0, high=1.0)}, {"u": 0.5})
    assert latch.write({"u": 7.0, "other": 1.0}) is None
    assert latch.values == {"u": 1.0}
    latch.stepped()
    assert latch.write({"u": float("nan")}) is None
    assert latch.values == {"u": 1.0}


def test_a_step_owed_sees_everything_written_before_it() -> None:
    inputs = {n: Channel(n, low=0.0, high=1.0) for n in ("a", "b")}
    latch = InputLatch(inputs, {"a": 0.0, "b": 0.0})
    latch.write({"a": 1.0})
    latch.write({"b": 1.0})
    assert latch.write({"a": 0.0}) == {"a": 1.0, "b": 1.0}
    # the new value is the unseen one now: replacing it again owes another step
    assert latch.write({"a": 1.0}) == {"a": 0.0, "b": 1.0}
