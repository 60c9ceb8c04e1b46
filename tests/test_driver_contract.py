"""The driver contract checker (drivers/check.py) over every registered driver, each on a
machine it can reach in a test: SimDriver over every registered plant, ModbusDriver against
a plant served by ``carlatune serve`` and against the third-party drive, CanDriver on
python-can's ``virtual`` bus; and a driver that breaks the contract, caught."""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import pytest
import yaml
from carlatune.drivers.base import Driver
from carlatune.drivers.check import UNKNOWN, check_driver
from carlatune.drivers.registry import available, driver_class
from carlatune.drivers.sim.driver import SimDriver
from carlatune.drivers.sim.plant import PLANTS, make_plant

from tests.served import profile_copy, serving
from tests.thirdparty_drive import running
from tests.toy_plant import NAME, ServedCan, ToyLag, free_port, toy_maps

THIRDPARTY = Path(__file__).resolve().parent / "data" / "thirdparty"
#: the registered drivers this file checks, each by a test below
CHECKED = {"sim", "modbus", "can"}


def test_every_registered_driver_is_checked_here() -> None:
    assert set(available()) <= CHECKED, "a driver without a contract test: add one below"


def test_the_sim_driver_keeps_the_contract_over_every_registered_plant() -> None:
    problems = {name: check_driver(SimDriver(make_plant(name), seed=1))
                for name in sorted(PLANTS)}
    assert problems == {name: [] for name in sorted(PLANTS)}


@pytest.mark.timeout(60)
def test_the_modbus_driver_keeps_it_against_a_served_plant(tmp_path: Path) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    profile = profile_copy("linear-motor-modbus", tmp_path, url=url)
    section = yaml.safe_load(profile.read_text())["driver"]["modbus"]
    driver = driver_class("modbus").from_config(section, base_dir=tmp_path)
    with serving("linear-motor", "--modbus", url, log=tmp_path / "serve.log"):
        assert check_driver(driver) == []


@pytest.mark.timeout(60)
def test_the_modbus_driver_keeps_it_against_the_third_party_drive() -> None:
    port = free_port()
    section = yaml.safe_load((THIRDPARTY / "tank.yaml").read_text())["driver"]["modbus"]
    section["url"] = f"tcp://127.0.0.1:{port}"
    driver = driver_class("modbus").from_config(section, base_dir=THIRDPARTY)
    with running(port) as drive:
        assert check_driver(driver) == []
        held = drive.holding()
    # what the check wrote was what the drive held: the operator's settings are still there
    assert held["kp"] == pytest.approx(1.2) and held["mode"] == 1.0


@pytest.fixture
def can_bus(tmp_path: Path) -> Iterator[tuple[Path, str]]:
    """The toy plant answering on a ``virtual`` CAN channel from a thread: its map folder
    and the channel."""
    with ServedCan() as served:
        yield toy_maps(tmp_path), served.channel


@pytest.mark.timeout(30)
def test_the_can_driver_keeps_it_on_a_virtual_bus(can_bus: tuple[Path, str]) -> None:
    maps_dir, channel = can_bus
    driver = driver_class("can").from_config(
        {"map": f"{NAME}.can.yaml", "interface": "virtual", "channel": channel,
         "bus_options": {}, "timeout": 1.0}, base_dir=maps_dir)
    assert check_driver(driver) == []


# -- a driver that breaks it ------------------------------------------------------------------

class Careless(SimDriver):
    """A backend that gets the contract wrong where a backend can: it sends before it
    checks, says an input does not read back while it does, gives a number for a lock key,
    closes every time it is asked, and reads one output short."""

    def write(self, values: Mapping[str, float]) -> None:
        self._require_open()
        self._write({k: v for k, v in values.items() if k in self.inputs})
        super().write(values)

    def reads_back(self, name: str) -> bool:
        return name != "gain"

    def lock_key(self) -> Any:  # the breach under test: not a string
        return 5

    def close(self) -> None:
        self._close()
        self._is_open = False

    def _read(self, names: Sequence[str]) -> Mapping[str, float]:
        return {n: self._last[n] for n in names if n != "cost"}


def test_a_driver_that_breaks_the_contract_is_caught_on_every_count() -> None:
    problems = check_driver(Careless(ToyLag(), seed=1))
    text = "\n".join(problems)
    assert all(p.startswith("driver 'sim': ") for p in problems)
    assert "lock_key() gave 5, not None or a string" in text
    assert ("reads_back('gain') is False, but read_back(['gain']) gave {'gain': 0.0} "
            "(None: the medium cannot tell)") in text
    # each refused write reached the backend: the good values beside the bad one went out
    for what in ("u = nan", "u = inf", "u = 20 above its limit 10",
                 "u = -20 below its limit -10"):
        assert f"write of {what} reached the backend" in text, what
    assert f"write of an unknown input {UNKNOWN!r} reached the backend" in text
    assert "a good write reached the backend 2 times, not once" in text
    assert "close() twice ran _close 2 times, not once" in text
    assert "read(None) raised DriverError: output 'cost': non-finite or missing" in text
    assert "read(['y', 'done', 'cost']) raised DriverError" in text
    assert len(problems) == 11, text


def test_a_driver_that_keeps_it_is_not_blamed_for_the_refusals() -> None:
    # the refusals happen in Driver.write: a backend counted by the checker sees none of them
    sent: list[dict[str, float]] = []

    class Recorded(SimDriver):
        def _write(self, values: Mapping[str, float]) -> None:
            sent.append(dict(values))
            super()._write(values)

    assert check_driver(Recorded(ToyLag(), seed=1)) == []
    assert sent == [{"u": 0.0, "gain": 0.0, "start": 0.0}]


def test_an_open_driver_is_not_checked() -> None:
    with SimDriver(ToyLag(), seed=1) as d:
        assert check_driver(d) == ["driver 'sim': is open before open() was called"]


def test_a_driver_without_channels_is_not_asked_more() -> None:
    class Empty(Driver):
        kind = "empty"

        def __init__(self) -> None:
            super().__init__({}, {})

        def _open(self) -> None:
            raise AssertionError("opened")

        def _close(self) -> None: ...

        def _write(self, values: Mapping[str, float]) -> None: ...

        def _read(self, names: Sequence[str]) -> Mapping[str, float]:
            return {}

    assert check_driver(Empty()) == [
        "driver 'empty': has no inputs (a mapping of name -> Channel)",
        "driver 'empty': has no outputs (a mapping of name -> Channel)"]
