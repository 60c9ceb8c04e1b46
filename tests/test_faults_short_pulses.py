"""A served machine on a busy computer: a start pulse (1 then 0, or 0 then 1) that lands
between two of the plant's steps must still be seen by the plant, as a PLC scanning its
inputs would have seen it. Driven directly, no sockets, no sleeps."""

from __future__ import annotations

import asyncio

import cantools
import yaml
from carlatune.drivers.can.bus import BusConfig
from carlatune.drivers.can.dbc import CanLayout
from carlatune.drivers.modbus.mapfile import parse_modbus_map
from carlatune.drivers.serve import maps
from carlatune.drivers.serve.can import CanPlantServer
from carlatune.drivers.serve.modbus import ModbusPlantDevice

from tests.toy_plant import NAME, ToyLag


def modbus_device() -> tuple[ModbusPlantDevice, list[int]]:
    plant = ToyLag()
    mmap = parse_modbus_map(yaml.safe_load(maps.modbus_map_text(NAME, plant)), "toy")
    device = ModbusPlantDevice(plant, mmap)
    holding = [0] * 6  # u, gain, start: float32 each, from address 0
    return device, holding


def write(device: ModbusPlantDevice, holding: list[int], name: str, value: float) -> None:
    """One write request as the server runs it: the device's check, then the store."""
    reg = device.registers[name]
    words = reg.encode(value)
    result = asyncio.run(device._action(16, 0, reg.address, reg.size, holding, words))
    assert result is None
    holding[reg.address:reg.address + reg.size] = words


def test_modbus_a_pulse_between_steps_is_stepped_on() -> None:
    device, holding = modbus_device()
    write(device, holding, "u", 1.0)
    write(device, holding, "gain", 2.0)
    write(device, holding, "start", 1.0)
    assert device.steps == 0  # nothing replaced yet: the next batch will see it all
    write(device, holding, "start", 0.0)  # before any step: the 1 would vanish
    assert device.steps == 1
    assert device.latched == {"u": 1.0, "gain": 2.0, "start": 1.0}
    assert device.outputs["y"] > 0.0  # the plant ran on u = 1, gain = 2 from the edge


def test_modbus_rewriting_the_same_value_costs_no_step() -> None:
    device, holding = modbus_device()
    write(device, holding, "gain", 2.0)
    write(device, holding, "gain", 2.0)
    write(device, holding, "u", 1.0)
    assert device.steps == 0


def can_server() -> CanPlantServer:
    plant = ToyLag()
    db = cantools.database.load_string(maps.dbc_text(NAME, plant), "dbc")
    layout = CanLayout.build(db, maps.command_frames(plant), "commands")
    return CanPlantServer(plant, layout, BusConfig("virtual", "unused"))


def test_can_a_pulse_between_steps_is_kept_for_the_plant() -> None:
    server = can_server()
    server.latch({"u": 1.0, "gain": 2.0})   # Command1
    server.latch({"start": 1.0})            # Command2
    server.latch({"start": 0.0})            # replaced before any step
    pending, latest = server.take_inputs()
    assert pending == [{"u": 1.0, "gain": 2.0, "start": 1.0}]
    assert latest == {"u": 1.0, "gain": 2.0, "start": 0.0}
    # after a step nothing is pending, and repeats of a frame (a periodic command) add none
    server.latch({"start": 0.0})
    server.latch({"start": 0.0})
    assert server.take_inputs()[0] == []
