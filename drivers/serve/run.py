"""Serve a simulated machine over Modbus or CAN until Ctrl-C or SIGTERM.

The machine is a simulated profile's plant with its options, or a bare plant
(:mod:`carlatune.machines` says which a name means). The register map, DBC
and bus come from the plant's files in ``profiles/maps/`` (the same files its profiles read,
so with no address given the server listens where the profile points; the process plant's
are the hand-written ``pid-loop`` files, :data:`maps.HAND_WRITTEN`); a registered plant
without shipped files is served with the generator's maps.
SIGTERM ends the serve normally (exit 0); Ctrl-C ends it as an interruption (exit 130).
Either way the listener is closed and the bus shut down first.
"""

from __future__ import annotations

import asyncio
import dataclasses
import signal
from collections.abc import Callable
from importlib.resources import files
from pathlib import Path
from types import FrameType
from typing import Any

import cantools
from cantools.database.can import Database
from carlatune.drivers.can.bus import BusConfig, parse_bus
from carlatune.drivers.can.dbc import CanLayout, load_database
from carlatune.drivers.can.driver import MAP_KEYS
from carlatune.drivers.modbus.mapfile import ModbusMap, load_modbus_map, parse_modbus_map
from carlatune.drivers.modbus.url import ModbusUrl, parse_url
from carlatune.drivers.section import Place, Section
from carlatune.drivers.serve import maps
from carlatune.drivers.serve.can import CanPlantServer
from carlatune.drivers.serve.modbus import ModbusPlantDevice, serve_modbus
from carlatune.drivers.sim.plant import Plant

from carlatune.errors import UsageError
from carlatune.machines import resolve_machine
from carlatune.yamlload import parse_yaml, read_yaml


def shipped_maps_dir() -> Path:
    return Path(str(files("carlatune.profiles"))) / "maps"


def machine_modbus_map(machine: str, plant: Plant) -> ModbusMap:
    path = shipped_maps_dir() / f"{maps.served_stem(machine)}.modbus.yaml"
    if path.is_file():
        return load_modbus_map(path)
    doc = parse_yaml(maps.modbus_map_text(machine, plant), f"generated map of {machine}")
    return parse_modbus_map(doc.data, Place.top(doc))


def machine_can_files(machine: str, plant: Plant) -> tuple[Section, Database]:
    path = shipped_maps_dir() / f"{maps.served_stem(machine)}.can.yaml"
    if path.is_file():
        doc = read_yaml(path, "CAN map")
        section = Section(doc.data, Place.top(doc), MAP_KEYS)
        db = load_database(path.parent / section.string("dbc"), section.place("dbc"))
    else:
        section = Section(maps.can_map_data(machine, plant), f"generated map of {machine}",
                          MAP_KEYS)
        loaded = cantools.database.load_string(maps.dbc_text(machine, plant), "dbc")
        assert isinstance(loaded, Database)
        db = loaded
    return section, db


def modbus_address(mmap: ModbusMap, url_text: str | None) -> ModbusUrl:
    """The address given, else the map file's (where the machine's profile points)."""
    return parse_url(url_text or mmap.url or maps.DEFAULT_MODBUS_URL, "--modbus")


def _announce(text: str, on_ready: Callable[[str], None] | None) -> Callable[[], None]:
    return lambda: on_ready(text) if on_ready is not None else None


def serve_modbus_machine(machine: str, url_text: str | None, *, time_scale: float = 1.0,
                         seed: int | None = None, device_id: int | None = None,
                         on_ready: Callable[[str], None] | None = None) -> None:
    served = resolve_machine(machine)
    plant = served.build()
    mmap = machine_modbus_map(served.plant, plant)
    url = modbus_address(mmap, url_text)
    if device_id is None:
        device_id = mmap.device_id if mmap.device_id is not None else maps.DEFAULT_DEVICE_ID
    device = ModbusPlantDevice(plant, mmap, time_scale=time_scale, seed=seed,
                               device_id=device_id)
    ready = _announce(f"serving {served.label(machine)} over Modbus at {url} (device "
                      f"{device_id}, time scale {time_scale:g}); Ctrl-C or SIGTERM stops",
                      on_ready)

    async def main() -> int | None:
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        caught: list[int] = []

        def stop_on(signum: int) -> None:
            caught.append(signum)
            stop.set()

        for signum in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(signum, stop_on, signum)
        try:
            await serve_modbus(device, url, stop, ready)
        finally:
            for signum in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(signum)
        return caught[0] if caught else None

    if asyncio.run(main()) == signal.SIGINT:
        raise KeyboardInterrupt


def can_bus(section: Section, spec: str | None) -> BusConfig:
    if spec:
        return parse_bus(spec, "--can")
    return BusConfig(section.string("interface"), str(section.raw("channel")),
                     section.integer("bitrate", low=1, high=10_000_000)
                     if section.has("bitrate") else None,
                     dict(section.mapping("bus_options")))


def host_only(bus: BusConfig) -> BusConfig:
    """A served ``udp_multicast`` bus keeps its frames on this host unless told otherwise.

    python-can binds the group on every interface and sends with a time to live of 1, so a
    served machine would be on the local network for anyone to drive; a time to live of 0
    delivers to the processes of this host only (``,hop_limit=1`` in ``--can`` to reach the
    network, as ``--modbus tcp://0.0.0.0:1502`` does for Modbus)."""
    if bus.interface != "udp_multicast" or "hop_limit" in bus.options:
        return bus
    return dataclasses.replace(bus, options={**bus.options, "hop_limit": 0})


def serve_can_machine(machine: str, spec: str | None, *, time_scale: float = 1.0,
                      seed: int | None = None,
                      on_ready: Callable[[str], None] | None = None) -> None:
    served = resolve_machine(machine)
    plant = served.build()
    section, db = machine_can_files(served.plant, plant)
    layout = CanLayout.build(db, [str(k) for k in section.mapping("commands")],
                             section.place("commands"))
    bus = host_only(can_bus(section, spec))
    server = CanPlantServer(plant, layout, bus, time_scale=time_scale, seed=seed)
    caught: list[int] = []

    def handler(signum: int, frame: FrameType | None) -> None:
        caught.append(signum)
        server.stop.set()

    previous: dict[int, Any] = {s: signal.signal(s, handler)
                                for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        server.serve(_announce(f"serving {served.label(machine)} over CAN on {bus} (time "
                               f"scale {time_scale:g}); Ctrl-C or SIGTERM stops", on_ready))
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)
    if caught and caught[0] == signal.SIGINT:
        raise KeyboardInterrupt


def serve_machine(machine: str, *, modbus: str | None, can: str | None,
                  time_scale: float = 1.0, seed: int | None = None,
                  device_id: int | None = None,
                  on_ready: Callable[[str], None] | None = None) -> None:
    """``modbus``/``can``: None = not this medium, "" = the machine's default address;
    ``device_id``: the Modbus unit served (None: the register map's)."""
    if (modbus is None) == (can is None):
        raise UsageError("serve: give exactly one of --modbus or --can")
    if device_id is not None and modbus is None:
        raise UsageError("--device-id: a Modbus unit id; a CAN bus has none")
    if not time_scale > 0:
        raise UsageError(f"--time-scale: must be > 0, got {time_scale:g}")
    if modbus is not None:
        serve_modbus_machine(machine, modbus, time_scale=time_scale, seed=seed,
                             device_id=device_id, on_ready=on_ready)
    else:
        serve_can_machine(machine, can, time_scale=time_scale, seed=seed, on_ready=on_ready)
