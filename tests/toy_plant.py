"""A small plant for the field-bus tests: a first-order lag with the trial convention.

``y`` follows ``gain * u`` with time constant ``tau``; a rising edge of ``start`` begins an
episode from ``y = 0``; ``done`` becomes 1 after ``episode`` seconds; ``cost`` integrates
``|gain * u - y|`` over the episode. Run as a script it is the ``carlatune`` command line
with this plant registered, so tests can serve it in a separate process.
"""

from __future__ import annotations

import copy
import itertools
import math
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from carlatune.drivers.base import Channel
from carlatune.drivers.sim.plant import PLANTS, Plant, register_plant

if TYPE_CHECKING:
    from carlatune.drivers.serve.can import CanPlantServer
    from pymodbus.pdu import ModbusPDU

NAME = "toy-bus"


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


# -- helpers for the field-bus tests ---------------------------------------------------------
#: what :func:`toy_profile` starts from, after its name, machine and driver: the gain tuned,
#: u stepped to 1 as the trial starts, the trial ended by done, the reward -final(cost)
PROFILE: dict[str, Any] = {
    "parameters": {"gain": {"low": 0.0, "high": 5.0, "baseline": 1.0}},
    "signals": {"y": {}, "done": {}, "cost": {}},
    "trial": {"duration": 1.2, "sample_rate": 20,
              "excitation": [{"at": 0.0, "write": {"u": 1.0}}],
              "end_when": [{"signal": "done", "above": 0.5}]},
    "reward": {"terms": [{"metric": "final", "signal": "cost", "weight": -1.0}]},
    "stop": {"trials": 2},
    "seed": 5,
}


def _merged(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(dict(base))
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def toy_profile(name: str, driver: Mapping[str, Any], **sections: Any) -> str:
    """The text of a profile of the toy plant's field-bus twin (``machine: toy-bus``,
    :data:`PROFILE`), named ``name``, with the driver section ``driver`` (``{"modbus":
    {...}}``). ``sections`` are
    merged over its top-level keys: a mapping into a mapping key by key (``parameters=
    {"gain": {"high": 3.0}}`` keeps the gain's low and baseline), anything else, a list
    included, replaces."""
    import yaml

    data = _merged({"name": name, "machine": NAME, "driver": dict(driver), **PROFILE}, sections)
    return yaml.safe_dump(data, sort_keys=False)


def toy_maps(folder: Path) -> Path:
    """``folder``, holding the toy plant's map files (``toy-bus.modbus.yaml``,
    ``toy-bus.can.yaml``, ``toy-bus.dbc``), as ``carlatune serve`` serves it."""
    from carlatune.drivers.serve.maps import generated_files

    for name, text in generated_files(NAME, ToyLag()).items():
        (folder / name).write_text(text)
    return folder


_can_channels = itertools.count()


def can_channel() -> str:
    """A python-can ``virtual`` channel no other test uses: virtual channels are global to
    the process, so a fresh name keeps any other test's bus off this one."""
    return f"carlatune-toy-{next(_can_channels)}-{time.monotonic_ns()}"


class ServedCan:
    """A plant (the toy plant unless given) answering on a python-can ``virtual`` channel
    (``channel``, a fresh one unless given) from a thread, for one test; ``server`` is what
    it latched."""

    def __init__(self, plant: Plant | None = None, *, channel: str | None = None,
                 time_scale: float = 1.0) -> None:
        from carlatune.drivers.can.bus import BusConfig
        from carlatune.drivers.can.dbc import CanLayout
        from carlatune.drivers.serve.can import CanPlantServer
        from carlatune.drivers.serve.run import machine_can_files

        self.channel = channel if channel is not None else can_channel()
        self.plant = plant if plant is not None else ToyLag()
        section, db = machine_can_files(NAME, self.plant)
        layout = CanLayout.build(db, list(section.mapping("commands")), "commands")
        self.server: CanPlantServer = CanPlantServer(
            self.plant, layout, BusConfig("virtual", self.channel), time_scale=time_scale)
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self.server.serve, args=(self._ready.set,),
                                        daemon=True)

    def __enter__(self) -> ServedCan:
        self._thread.start()
        if not self._ready.wait(5):
            raise RuntimeError("the toy CAN server did not start")
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.stop.set()
        self._thread.join(5)


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@dataclass(frozen=True)
class Request:
    """One request as the served device received it."""

    function_code: int
    address: int
    count: int
    registers: tuple[int, ...]


class ServedModbus:
    """The toy plant served over Modbus in a thread (its own event loop), for one test.

    ``requests`` lists every request received, in order; ``tamper`` may change a request's
    pdu before the device handles it (a device that does not keep what it is sent)."""

    def __init__(self, url: str, plant: Plant | None = None, time_scale: float = 1.0,
                 extra: Mapping[str, object] | None = None,
                 tamper: Callable[[ModbusPDU], None] | None = None) -> None:
        import asyncio
        import threading

        import yaml
        from carlatune.drivers.modbus.mapfile import parse_modbus_map
        from carlatune.drivers.modbus.url import parse_url
        from carlatune.drivers.serve.maps import modbus_map_text
        from carlatune.drivers.serve.modbus import ModbusPlantDevice

        self.plant = plant if plant is not None else ToyLag()
        data = yaml.safe_load(modbus_map_text(NAME, self.plant))
        data["channels"].update(extra or {})
        self.map_text = yaml.safe_dump(data, sort_keys=False)
        mmap = parse_modbus_map(data, "toy map")
        self.url = parse_url(url)
        self.device = ModbusPlantDevice(self.plant, mmap, time_scale=time_scale)
        self._ready = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.error: BaseException | None = None
        self.requests: list[Request] = []
        self._tamper = tamper

    def _trace(self, sending: bool, pdu: ModbusPDU) -> ModbusPDU:
        if not sending:
            if self._tamper is not None:
                self._tamper(pdu)
            # functions 5 and 6 carry one value and no count
            count = pdu.count or len(pdu.registers) or len(pdu.bits)
            self.requests.append(Request(pdu.function_code, pdu.address, count,
                                         tuple(pdu.registers)))
        return pdu

    def _run(self) -> None:
        import asyncio

        from carlatune.drivers.serve.modbus import serve_modbus

        async def main() -> None:
            self._loop = asyncio.get_running_loop()
            self._stop = asyncio.Event()
            await serve_modbus(self.device, self.url, self._stop, self._ready.set,
                               trace_pdu=self._trace)

        try:
            asyncio.run(main())
        except BaseException as err:
            self.error = err
            self._ready.set()

    def __enter__(self) -> ServedModbus:
        self._thread.start()
        if not self._ready.wait(10) or self.error is not None:
            raise RuntimeError(f"the toy server did not start: {self.error!r}")
        return self

    def __exit__(self, *exc: object) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(10)
