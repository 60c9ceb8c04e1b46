"""ModbusDriver against a real pymodbus server (the toy plant served on a free port)."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from carlatune.drivers.modbus.driver import ModbusDriver, exception_text
from carlatune.drivers.registry import driver_class
from pymodbus.pdu import ModbusPDU

from carlatune.errors import DriverError, DriverTimeout, LinkError, ProfileError, UsageError
from tests.peers import SilentPeer
from tests.toy_plant import ServedModbus, free_port

HERE = Path(__file__).resolve().parent


@pytest.fixture
def served() -> Iterator[ServedModbus]:
    with ServedModbus(f"tcp://127.0.0.1:{free_port()}") as srv:
        yield srv


def driver_for(srv: ServedModbus, tmp_path: Path, **keys: object) -> ModbusDriver:
    (tmp_path / "toy.modbus.yaml").write_text(srv.map_text)
    config = {"map": "toy.modbus.yaml", "url": str(srv.url), "timeout": 0.3, "retries": 1,
              "backoff": 0.05, **keys}
    driver = driver_class("modbus").from_config(config, base_dir=tmp_path)
    assert isinstance(driver, ModbusDriver)
    return driver


def counted(config: dict[str, object], tmp_path: Path) -> tuple[ModbusDriver, list[float]]:
    """The driver of ``config`` with its backoffs recorded instead of slept: one entry
    before each retry, so the attempts are counted, not timed."""
    d = ModbusDriver.from_config(config, base_dir=tmp_path)
    backoffs: list[float] = []
    return ModbusDriver(d.url, d.registers, device_id=d.device_id, timeout=d.timeout,
                        retries=d.retries, backoff=d.backoff, backoff_max=d.backoff_max,
                        verify_writes=d.verify_writes, clock=d.clock,
                        sleeper=backoffs.append), backoffs


Y = {"y": {"table": "input", "address": 0, "type": "int16"}}


@pytest.mark.timeout(20)
def test_writes_reach_the_plant_and_outputs_come_back(served: ServedModbus,
                                                      tmp_path: Path) -> None:
    with driver_for(served, tmp_path, verify_writes=True) as d:
        assert set(d.inputs) == {"u", "gain", "start"}
        assert {"y", "done", "cost"} <= set(d.outputs)
        d.write({"u": 2.0, "gain": 1.5, "start": 1.0})
        assert d.read(["u", "gain"]) == {"u": 2.0, "gain": 1.5}
        deadline = time.monotonic() + 5
        y = 0.0
        while time.monotonic() < deadline:
            y = d.read(["y"])["y"]
            if y > 2.9:
                break
            time.sleep(0.02)
        assert 2.9 < y <= 3.0  # gain * u, approached with tau = 0.1 s
        assert served.device.latched["gain"] == 1.5
        # what the device holds for the inputs (the base class's read_back hook)
        assert d._read_back(["u", "gain"]) == {"u": 2.0, "gain": 1.5}


@pytest.mark.timeout(20)
def test_exception_responses_name_register_and_meaning(served: ServedModbus,
                                                       tmp_path: Path) -> None:
    data = yaml.safe_load(served.map_text)
    # a register the device does not have, and limits wider than the device accepts
    data["channels"]["ghost"] = {"table": "input", "address": 100, "type": "uint16"}
    data["channels"]["u"]["high"] = 100.0
    data["url"] = str(served.url)
    (tmp_path / "wide.yaml").write_text(yaml.safe_dump(data))
    d = ModbusDriver.from_config({"map": "wide.yaml", "timeout": 0.3}, base_dir=tmp_path)
    with d:
        with pytest.raises(DriverError, match=r"reading 'ghost' \(input 100\): Modbus "
                                              r"exception 2 \(illegal data address"):
            d.read(["ghost"])
        with pytest.raises(DriverError, match=r"writing 50 to 'u' \(holding 0, float32\): "
                                              r"Modbus exception 3 \(illegal data value"):
            d.write({"u": 50.0})
        # the connection survives an exception response
        assert d.read(["u"])["u"] == 0.0


@pytest.mark.timeout(20)
def test_exception_responses_say_what_to_check(served: ServedModbus, tmp_path: Path) -> None:
    data = yaml.safe_load(served.map_text)
    data["channels"]["ghost"] = {"table": "input", "address": 100, "type": "uint16"}
    (tmp_path / "ghost.yaml").write_text(yaml.safe_dump(data))
    config = {"map": "ghost.yaml", "url": str(served.url), "timeout": 0.3, "retries": 0}
    with ModbusDriver.from_config(config, base_dir=tmp_path) as d, \
            pytest.raises(DriverError) as err:
        d.read(["ghost"])
    assert str(err.value) == (
        "reading 'ghost' (input 100): Modbus exception 2 (illegal data address: the device "
        "has no register at that address): check the map's address and its base: addresses "
        "are 0-based, as on the wire (a manual's register 40001 or 1 is holding 0)")
    # a unit the server does not have: pymodbus' server answers as gateways do, 4 (3.16.1)
    # or 11 (3.16.3); either way the message sends the user to the device id
    wrong = {**config, "device_id": 7, "retries": 2}
    with ModbusDriver.from_config(wrong, base_dir=tmp_path) as d:
        asked = len(served.requests)
        with pytest.raises(DriverError) as err:
            d.read(["y"])
        assert len(served.requests) == asked + 1  # an answer: not retried
    message = str(err.value)
    assert message.startswith("reading 'y' (input 0..1): Modbus exception ")
    if "Modbus exception 4 " in message:
        assert "check device_id (7): a gateway, or a server holding several units" in message
    else:
        assert message.endswith(exception_text(11, 7))
    assert exception_text(11, 3) == (
        "Modbus exception 11 (gateway target device failed to respond): check device_id (3), "
        "and that the device behind the gateway is powered and wired (serial line, baud "
        "rate, parity)")
    assert exception_text(10, 3).endswith("check device_id (3) and the gateway's routing: it "
                                          "has no path to that unit")
    assert exception_text(6, 1) == "Modbus exception 6 (device busy: try again later)"
    assert exception_text(99, 1) == "Modbus exception 99 (unknown code)"


def test_pymodbus_waits_the_configured_timeout_and_never_retries_by_itself(
        tmp_path: Path) -> None:
    """The bound of a request is the driver's: pymodbus' own retries (its default of
    about 12 s on a silent peer) are off, its timeout is the profile's."""
    for url in ("tcp://127.0.0.1:1502", "rtu:/dev/ttyUSB9?baudrate=19200"):
        d = ModbusDriver.from_config({"url": url, "timeout": 0.3, "map": Y},
                                     base_dir=tmp_path)
        client = d._make_client()  # built, not connected
        assert client.retries == 0, url
        assert client.comm_params.timeout_connect == 0.3, url
        assert client.comm_params.reconnect_delay == 0, url


@pytest.mark.timeout(20)
def test_connection_refused_is_a_bounded_driver_error(tmp_path: Path) -> None:
    port = free_port()
    d, backoffs = counted({"url": f"tcp://127.0.0.1:{port}", "retries": 4, "backoff": 0.5,
                           "backoff_max": 1.5, "timeout": 0.5, "map": Y}, tmp_path)
    with pytest.raises(DriverError, match=rf"connecting to tcp://127.0.0.1:{port}: .*"
                                          r"[Cc]onnection refused \(5 attempts\)$"):
        d.open()
    # one backoff before each of the 4 retries, doubling up to backoff_max
    assert backoffs == [0.5, 1.0, 1.5, 1.5]
    assert not d.is_open


@pytest.mark.timeout(20)
def test_a_stalled_peer_times_out_within_the_bound(tmp_path: Path) -> None:
    with SilentPeer() as peer:
        d, backoffs = counted({"url": peer.url, "retries": 1, "backoff": 0.0,
                               "timeout": 0.3, "map": Y}, tmp_path)
        with d, pytest.raises(DriverTimeout, match=r"reading 'y' \(input 0\): no answer "
                                                r"within 0.3 s \(2 attempts\)$"):
            d.read()
        peer.wait_until_hung_up()
    # retries + 1 requests, each on a new connection (a late answer to the first must not
    # be taken for the second's), and nothing more: pymodbus did not retry on its own
    assert len(peer.requests) == 2 and peer.connections == 2
    assert {r[7] for r in peer.requests} == {4}  # read input registers
    assert backoffs == [0.0]


SERVER = """
import sys; sys.path.insert(0, {here!r})
import asyncio, logging, yaml, toy_plant
from carlatune.drivers.modbus.mapfile import parse_modbus_map
from carlatune.drivers.modbus.url import parse_url
from carlatune.drivers.serve.modbus import ModbusPlantDevice, serve_modbus
from carlatune.drivers.serve.maps import modbus_map_text
logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
p = toy_plant.ToyLag()
text = modbus_map_text(toy_plant.NAME, p)
dev = ModbusPlantDevice(p, parse_modbus_map(yaml.safe_load(text), "m"))
async def main():
    await serve_modbus(dev, parse_url({url!r}), asyncio.Event(), lambda: print("ready", flush=True))
asyncio.run(main())
"""


@pytest.mark.timeout(30)
def test_served_machine_killed_mid_trial(tmp_path: Path) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    proc = subprocess.Popen([sys.executable, "-c", SERVER.format(here=str(HERE), url=url)],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        d, backoffs = counted(
            {"url": url, "timeout": 0.3, "retries": 2, "backoff": 0.05,
             "map": {"y": {"table": "input", "address": 0, "type": "float32"}}}, tmp_path)
        with d:
            assert d.read(["y"]) == {"y": 0.0}
            proc.kill()
            proc.wait(10)
            with pytest.raises(DriverError, match=r"reading 'y' \(input 0\.\.1\): connection "
                                                  r"to tcp://.* failed: .*\(3 attempts\)$"):
                d.read(["y"])
        assert backoffs == [0.05, 0.1]  # two retries, then it gives up
    finally:
        proc.kill()
        proc.wait(10)


@pytest.mark.timeout(20)
def test_reconnects_after_the_server_returns(tmp_path: Path) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    d = ModbusDriver.from_config(
        {"url": url, "timeout": 0.3, "retries": 3, "backoff": 0.05,
         "map": {"y": {"table": "input", "address": 0, "type": "float32"}}},
        base_dir=tmp_path)
    with ServedModbus(url):
        d.open()
        assert d.read(["y"]) == {"y": 0.0}
    with ServedModbus(url):  # a new server on the same port: the old socket is dead
        assert d.read(["y"]) == {"y": 0.0}
    d.close()


@pytest.mark.timeout(20)
def test_a_request_while_the_server_is_down_fails_and_the_next_reconnects(
        tmp_path: Path) -> None:
    """The restore's retries rely on it: no reopening, the next request finds the machine."""
    url = f"tcp://127.0.0.1:{free_port()}"
    d = ModbusDriver.from_config(
        {"url": url, "timeout": 0.3, "retries": 1, "backoff": 0.05,
         "map": {"y": {"table": "input", "address": 0, "type": "float32"}}},
        base_dir=tmp_path)
    with ServedModbus(url):
        d.open()
        assert d.read(["y"]) == {"y": 0.0}
    for _ in range(2):  # the connection is closed after each failure, and tried again
        with pytest.raises(LinkError, match=r"Connection refused \(2 attempts\)"):
            d.read(["y"])
    with ServedModbus(url):
        assert d.read(["y"]) == {"y": 0.0}
    d.close()


def test_config_errors_name_the_key(tmp_path: Path) -> None:
    base = {"url": "tcp://127.0.0.1:1", "map": {"y": {"table": "input", "address": 0,
                                                       "type": "int16"}}}
    with pytest.raises(ProfileError, match=r"driver\.modbus\.timout: unknown key \(did you "
                                           r"mean 'timeout'\?\)"):
        ModbusDriver.from_config({**base, "timout": 1}, base_dir=tmp_path)
    with pytest.raises(ProfileError, match=r"driver\.modbus\.retries: expected an integer"):
        ModbusDriver.from_config({**base, "retries": "many"}, base_dir=tmp_path)
    with pytest.raises(ProfileError, match=r"driver\.modbus\.map: no such file: .*nope\.yaml"):
        ModbusDriver.from_config({**base, "map": "nope.yaml"}, base_dir=tmp_path)
    with pytest.raises(ProfileError, match=r"driver\.modbus\.map\.y\.address: -1 is not in"):
        ModbusDriver.from_config({**base, "map": {"y": {"table": "input", "address": -1,
                                                         "type": "int16"}}},
                                 base_dir=tmp_path)
    with pytest.raises(UsageError, match=r"driver\.modbus\.url: unknown scheme"):
        ModbusDriver.from_config({**base, "url": "http://x"}, base_dir=tmp_path)
    with pytest.raises(ProfileError, match=r"driver\.modbus\.url: no address"):
        ModbusDriver.from_config({"map": base["map"]}, base_dir=tmp_path)


@pytest.mark.timeout(20)
def test_coils_discrete_inputs_and_integer_registers(tmp_path: Path) -> None:
    extra = {"run": {"table": "coil", "address": 5, "type": "bool"},
             "alarm": {"table": "discrete", "address": 2, "type": "bool"},
             "setpoint": {"table": "holding", "address": 20, "type": "int32", "scale": 0.01,
                          "word_order": "little", "low": -100.0, "high": 100.0}}
    with ServedModbus(f"tcp://127.0.0.1:{free_port()}", extra=extra) as srv, \
            driver_for(srv, tmp_path, verify_writes=True) as d:
        assert d.read(["run", "alarm", "setpoint"]) == {"run": 0.0, "alarm": 0.0,
                                                        "setpoint": 0.0}
        d.write({"run": 1.0, "setpoint": -12.34})
        assert d.read(["run", "setpoint"]) == {"run": 1.0, "setpoint": pytest.approx(-12.34)}
        assert "alarm" not in d.inputs  # a discrete input cannot be written


@pytest.mark.timeout(20)
def test_a_peer_answering_garbage_times_out(tmp_path: Path) -> None:
    with SilentPeer(answer=bytes(range(7, 90, 3))) as peer:  # not a Modbus frame
        d, backoffs = counted({"url": peer.url, "retries": 0, "timeout": 0.3, "map": Y},
                              tmp_path)
        # pymodbus' framer discards bytes that are no frame: no answer, after one request
        with d, pytest.raises(DriverTimeout, match=r"reading 'y' \(input 0\): no answer "
                                                r"within 0.3 s \(1 attempt\)$"):
            d.read()
        peer.wait_until_hung_up()
    assert len(peer.requests) == 1 and peer.connections == 1 and backoffs == []


# -- write sets: as few requests as the map allows ---------------------------------------------
def gains(address: int = 10, gap: int = 0, **keys: object) -> dict[str, object]:
    """kp, ki, kd as float32 holding registers from ``address``; ``gap`` registers before kd."""
    entry = {"table": "holding", "type": "float32", "low": 0.0, "high": 100.0, **keys}
    return {"kp": {**entry, "address": address}, "ki": {**entry, "address": address + 2},
            "kd": {**entry, "address": address + 4 + gap}}


def requests(srv: ServedModbus) -> list[tuple[int, int, int]]:
    return [(r.function_code, r.address, r.count) for r in srv.requests]


@pytest.mark.timeout(20)
def test_a_gain_set_on_adjacent_registers_is_one_request(tmp_path: Path) -> None:
    with ServedModbus(f"tcp://127.0.0.1:{free_port()}", extra=gains()) as srv, \
            driver_for(srv, tmp_path) as d:
        d.write({"kd": 0.125, "kp": 1.5, "ki": 0.25})  # the map's order, not the call's
        assert requests(srv) == [(16, 10, 6)]
        assert d.read(["kp", "ki", "kd"]) == {"kp": 1.5, "ki": 0.25, "kd": 0.125}


@pytest.mark.timeout(20)
def test_one_request_per_run_and_one_read_back_per_run(tmp_path: Path) -> None:
    extra = {**gains(gap=6),  # kp, ki at 10..13; kd at 20..21
             "mode": {"table": "holding", "address": 30, "type": "uint16"},
             "run": {"table": "coil", "address": 5, "type": "bool"},
             "enable": {"table": "coil", "address": 6, "type": "bool"},
             "horn": {"table": "coil", "address": 9, "type": "bool"}}
    with ServedModbus(f"tcp://127.0.0.1:{free_port()}", extra=extra) as srv, \
            driver_for(srv, tmp_path, verify_writes=True) as d:
        d.write({"kp": 1.0, "kd": 2.0, "ki": 3.0, "mode": 4.0, "enable": 1.0, "horn": 1.0,
                 "run": 1.0})
        # runs in the order of their first value in the call; each read back once
        assert requests(srv) == [(16, 10, 4), (3, 10, 4),   # kp, ki
                                 (16, 20, 2), (3, 20, 2),   # kd, after a gap
                                 (6, 30, 1), (3, 30, 1),    # a lone register: function 6
                                 (15, 5, 2), (1, 5, 2),     # run, enable
                                 (5, 9, 1), (1, 9, 1)]      # a lone coil: function 5
        assert d.read(["kp", "ki", "kd", "mode", "run", "enable", "horn"]) == {
            "kp": 1.0, "ki": 3.0, "kd": 2.0, "mode": 4.0, "run": 1.0, "enable": 1.0,
            "horn": 1.0}


@pytest.mark.timeout(20)
def test_a_refused_write_set_names_every_channel_and_lands_nowhere(
        served: ServedModbus, tmp_path: Path) -> None:
    data = yaml.safe_load(served.map_text)
    data["channels"]["u"]["high"] = 100.0  # wider than the device accepts
    data["url"] = str(served.url)
    (tmp_path / "wide.yaml").write_text(yaml.safe_dump(data))
    d = ModbusDriver.from_config({"map": "wide.yaml", "timeout": 0.3}, base_dir=tmp_path)
    with d:
        with pytest.raises(DriverError, match=r"^writing 50 to 'u', 1 to 'gain', 1 to 'start' "
                                              r"\(holding 0\.\.5\): Modbus exception 3 "
                                              r"\(illegal data value"):
            d.write({"u": 50.0, "gain": 1.0, "start": 1.0})
        assert requests(served) == [(16, 0, 6)]  # an answer: not retried
        # the device refused the request whole: no channel of the set holds its new value
        assert d.read(["u", "gain", "start"]) == {"u": 0.0, "gain": 0.0, "start": 0.0}


@pytest.mark.timeout(20)
def test_little_word_order_round_trips_through_a_grouped_write(tmp_path: Path) -> None:
    extra = gains(word_order="little", low=-100.0)
    with ServedModbus(f"tcp://127.0.0.1:{free_port()}", extra=extra) as srv, \
            driver_for(srv, tmp_path, verify_writes=True) as d:
        d.write({"kp": 1.5, "ki": 0.25, "kd": -2.0})
        # CDAB: the low word of each float32 first (1.5 = 0x3FC00000, 0.25 = 0x3E800000,
        # -2 = 0xC0000000)
        assert srv.requests[0].function_code == 16
        assert srv.requests[0].registers == (0x0000, 0x3FC0, 0x0000, 0x3E80, 0x0000, 0xC000)
        assert d.read(["kp", "ki", "kd"]) == {"kp": 1.5, "ki": 0.25, "kd": -2.0}


@pytest.mark.timeout(20)
def test_verify_names_the_channels_the_device_did_not_keep(tmp_path: Path) -> None:
    def drop_ki(pdu: ModbusPDU) -> None:  # a device that keeps 0 for ki
        if pdu.function_code == 16:
            pdu.registers = [*pdu.registers[:2], 0, 0, *pdu.registers[4:]]

    with ServedModbus(f"tcp://127.0.0.1:{free_port()}", extra=gains(), tamper=drop_ki) as srv, \
            driver_for(srv, tmp_path, verify_writes=True) as d:
        with pytest.raises(DriverError) as err:
            d.write({"kp": 1.5, "ki": 0.25, "kd": 0.125})
        assert str(err.value) == ("verify after write: 'ki' (holding 12, float32) reads back "
                                  "0, not the 0.25 written")
        assert requests(srv) == [(16, 10, 6), (3, 10, 6)]


@pytest.mark.timeout(20)
def test_a_run_longer_than_one_request_is_split(tmp_path: Path) -> None:
    extra = {f"r{i}": {"table": "holding", "address": 100 + i, "type": "uint16"}
             for i in range(130)}
    with ServedModbus(f"tcp://127.0.0.1:{free_port()}", extra=extra) as srv, \
            driver_for(srv, tmp_path) as d:
        d.write({f"r{i}": float(i) for i in range(130)})
        assert requests(srv) == [(16, 100, 123), (16, 223, 7)]  # 123: function 16's limit
        assert d.read([f"r{i}" for i in (0, 122, 123, 129)]) == {
            "r0": 0.0, "r122": 122.0, "r123": 123.0, "r129": 129.0}
