"""CanDriver on python-can's ``virtual`` bus (one process): the toy plant served in a thread."""

from __future__ import annotations

import collections
import time
from collections.abc import Iterator
from pathlib import Path

import can
import pytest
from carlatune.drivers.can.driver import CanDriver
from carlatune.drivers.registry import driver_class
from carlatune.drivers.serve.can import CanPlantServer

from carlatune.errors import DriverError, DriverTimeout, ProfileError
from tests.toy_plant import NAME, ServedCan, can_channel, toy_maps


@pytest.fixture
def maps_dir(tmp_path: Path) -> Path:
    return toy_maps(tmp_path)


@pytest.fixture
def channel() -> str:
    return can_channel()


def make_driver(maps_dir: Path, channel: str, **keys: object) -> CanDriver:
    config = {"map": f"{NAME}.can.yaml", "interface": "virtual", "channel": channel,
              "bus_options": {}, "timeout": 1.0, **keys}
    driver = driver_class("can").from_config(config, base_dir=maps_dir)
    assert isinstance(driver, CanDriver)
    return driver


@pytest.fixture
def served(channel: str) -> Iterator[CanPlantServer]:
    with ServedCan(channel=channel) as served:
        yield served.server


@pytest.mark.timeout(20)
def test_commands_reach_the_plant_and_signals_come_back(served: CanPlantServer,
                                                        maps_dir: Path, channel: str) -> None:
    with make_driver(maps_dir, channel) as d:
        assert set(d.inputs) == {"u", "gain", "start"}
        assert set(d.outputs) == {"y", "done", "cost"}
        assert d.inputs["u"].unit == "V" and d.inputs["gain"].high == 5.0
        d.write({"u": 1.0, "gain": 2.0})
        d.write({"start": 1.0})  # Command1 keeps u and gain
        deadline = time.monotonic() + 5
        while d.read(["y"])["y"] < 1.9 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert 1.9 < d.read(["y"])["y"] <= 2.0
        assert served.latched == {"u": 1.0, "gain": 2.0, "start": 1.0}


@pytest.mark.timeout(20)
def test_an_undecodable_frame_is_named(maps_dir: Path, channel: str) -> None:
    with make_driver(maps_dir, channel) as d, \
            can.Bus(interface="virtual", channel=channel, ignore_config=True) as other:
        other.send(can.Message(arbitration_id=0x200, data=b"\x01\x02\x03",
                               is_extended_id=False))
        with pytest.raises(DriverError, match=r"signal 'y' in frame 'Status1' \(0x200\): the "
                                              r"last frame does not decode: .*3 instead of 8"):
            d.read(["y"])


@pytest.mark.timeout(20)
def test_no_frame_within_the_timeout(maps_dir: Path, channel: str) -> None:
    """The read gives up once its clock has passed ``timeout`` since the bus opened; the
    clock is a counter here, stepping 0.125 s at each look (binary fractions: exact)."""
    looks: list[float] = []

    def clock() -> float:
        looks.append(len(looks) * 0.125)
        return looks[-1]

    base = make_driver(maps_dir, channel, timeout=0.25)
    d = CanDriver(base.bus_config, base.layout, timeout=base.timeout, monotonic=clock)
    with d, pytest.raises(DriverTimeout, match=r"signal 'cost' in frame 'Status2' "
                                            r"\(0x201\): no frame within 0.25 s of opening "
                                            r"the bus"):
        d.read(["cost"])
    # opened at 0; waited at 0.125; gave up at 0.25, the first look past the timeout
    assert looks == [0.0, 0.125, 0.25]


@pytest.mark.timeout(20)
def test_stale_signals_are_refused(maps_dir: Path, channel: str) -> None:
    fake = [100.0]
    config = {"map": f"{NAME}.can.yaml", "interface": "virtual", "channel": channel,
              "bus_options": {}, "signals": {"y": {"stale_after": 0.1}}}
    base = CanDriver.from_config(config, base_dir=maps_dir)
    d = CanDriver(base.bus_config, base.layout, stale_after={"y": 0.1}, default_stale=5.0,
                  monotonic=lambda: fake[0])
    with d, can.Bus(interface="virtual", channel=channel, ignore_config=True) as other:
        frame = d.layout.db.get_message_by_name("Status1")
        other.send(can.Message(arbitration_id=0x200, data=frame.encode({"y": 1.5, "done": 0.0}),
                               is_extended_id=False))
        assert d.read(["y"]) == {"y": 1.5}
        fake[0] += 0.05
        assert d.read(["y", "done"]) == {"y": 1.5, "done": 0.0}
        fake[0] += 0.1
        assert d.read(["done"]) == {"done": 0.0}  # its own limit (5 s) is not reached
        with pytest.raises(DriverTimeout, match=r"signal 'y' in frame 'Status1' \(0x200\): "
                                                r"stale, last frame 0.15 s ago \(limit 0.1 s\)"):
            d.read(["y"])


@pytest.mark.timeout(20)
def test_periodic_command_frames(maps_dir: Path, channel: str) -> None:
    d = make_driver(maps_dir, channel, commands={"Command1": {"period": 0.02}, "Command2": {}})
    with can.Bus(interface="virtual", channel=channel, ignore_config=True) as other, d:
        d.write({"u": 3.0})
        d.write({"start": 1.0})  # Command2 has no period: sent once
        seen: collections.Counter[int] = collections.Counter()
        deadline = time.monotonic() + 10  # only a hung bus gets there
        while seen[0x100] < 8 and time.monotonic() < deadline:
            msg = other.recv(0.5)
            if msg is not None:
                seen[msg.arbitration_id] += 1
        assert seen == {0x100: 8, 0x101: 1}, seen
        # repeated by python-can's broadcast manager at the configured period (its gaps are
        # the machine's scheduling, not the driver's: not measured here)
        task = d._tasks["Command1"]
        assert isinstance(task, can.broadcastmanager.CyclicSendTaskABC)
        assert task.period == 0.02 and set(d._tasks) == {"Command1"}


@pytest.mark.timeout(20)
def test_a_write_sends_one_frame_per_command_message(maps_dir: Path, channel: str) -> None:
    # Command1 carries u and gain, Command2 start; neither has a period
    with can.Bus(interface="virtual", channel=channel, ignore_config=True) as other, \
            make_driver(maps_dir, channel) as d:
        d.write({"u": 3.0, "gain": 1.5})
        d.write({"gain": 2.5, "start": 1.0, "u": -1.0})
        frames: list[can.Message] = []
        while (msg := other.recv(0.3)) is not None:
            frames.append(msg)
        db = d.layout.db
        assert [(m.arbitration_id, db.decode_message(m.arbitration_id, m.data))
                for m in frames] == [(0x100, {"u": 3.0, "gain": 1.5}),
                                     (0x100, {"u": -1.0, "gain": 2.5}),
                                     (0x101, {"start": 1.0})]


@pytest.mark.timeout(20)
def test_a_bus_error_stops_reception_and_is_reported(maps_dir: Path, channel: str) -> None:
    d = make_driver(maps_dir, channel)
    d.open()
    assert d._bus is not None
    d._bus.shutdown()  # the adapter goes away under the driver
    with pytest.raises(DriverError, match=r"signal 'y' in frame 'Status1' \(0x200\): CAN bus "
                                          r"error on virtual:"):
        d.read(["y"])
    d.close()
    assert not d.is_open


def test_config_errors_name_the_key(maps_dir: Path) -> None:
    base = {"map": f"{NAME}.can.yaml"}
    with pytest.raises(ProfileError, match=r"driver\.can\.chanel: unknown key \(did you mean "
                                           r"'channel'\?\)"):
        CanDriver.from_config({**base, "chanel": "x"}, base_dir=maps_dir)
    with pytest.raises(ProfileError, match=r"driver\.can\.interface: 'virtul' is not one of "
                                           r".*did you mean 'virtual'"):
        CanDriver.from_config({**base, "interface": "virtul"}, base_dir=maps_dir)
    with pytest.raises(ProfileError, match=r"driver\.can\.commands\.Comand1: the database has "
                                           r"no frame 'Comand1' \(did you mean 'Command1'\?\)"):
        CanDriver.from_config({**base, "commands": {"Comand1": {}}}, base_dir=maps_dir)
    with pytest.raises(ProfileError, match=r"driver\.can\.signals\.yy: the database has no "
                                           r"signal 'yy' \(did you mean 'y'\?\)"):
        CanDriver.from_config({**base, "signals": {"yy": {"stale_after": 1}}},
                              base_dir=maps_dir)
    with pytest.raises(ProfileError, match=r"driver\.can\.commands\.Command1\.period: -1 is "
                                           r"not > 0"):
        CanDriver.from_config({**base, "commands": {"Command1": {"period": -1}}},
                              base_dir=maps_dir)
    with pytest.raises(ProfileError, match=r"driver\.can\.channel: required unless "
                                           r"use_can_conf"):
        CanDriver.from_config({"interface": "virtual", "dbc": f"{NAME}.dbc"},
                              base_dir=maps_dir)
    (maps_dir / "bad.dbc").write_text("BO_ nonsense")
    with pytest.raises(ProfileError, match=r"driver\.can\.dbc: .*bad\.dbc: not a CAN database"):
        CanDriver.from_config({"interface": "virtual", "channel": "x", "dbc": "bad.dbc"},
                              base_dir=maps_dir)


def test_can_conf_is_ignored_unless_asked(maps_dir: Path, channel: str,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", channel)
    with pytest.raises(ProfileError, match=r"driver\.can\.interface: required unless "
                                           r"use_can_conf"):
        CanDriver.from_config({"dbc": f"{NAME}.dbc"}, base_dir=maps_dir)
    d = CanDriver.from_config({"dbc": f"{NAME}.dbc", "use_can_conf": True},
                              base_dir=maps_dir)
    with d:
        assert d._bus is not None and d._bus.channel_info == f"Virtual bus channel {channel}"
