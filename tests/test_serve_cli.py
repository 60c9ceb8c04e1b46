"""``carlatune serve`` in a separate process: Modbus TCP, CAN over udp_multicast, stopping."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from carlatune.drivers.can.driver import CanDriver
from carlatune.drivers.modbus.driver import ModbusDriver
from carlatune.drivers.serve.maps import DEFAULT_CAN_GROUP
from click.testing import CliRunner

from carlatune.cli import main
from carlatune.errors import DriverError
from tests.toy_plant import NAME, free_port, toy_maps

TOY = Path(__file__).resolve().parent / "toy_plant.py"


@contextmanager
def serving(*args: str) -> Iterator[subprocess.Popen[str]]:
    proc = subprocess.Popen([sys.executable, str(TOY), "serve", NAME, *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        if not line.startswith("serving"):
            proc.kill()
            pytest.fail(f"serve did not start: {line}{proc.communicate()[1]}")
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)


@pytest.fixture
def maps_dir(tmp_path: Path) -> Path:
    return toy_maps(tmp_path)


def wait_for(read: object, deadline: float = 5.0) -> float:
    assert callable(read)
    end = time.monotonic() + deadline
    y = float(read())
    while y < 1.9 and time.monotonic() < end:
        time.sleep(0.02)
        y = float(read())
    return y


@pytest.mark.timeout(30)
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 0), (signal.SIGINT, 130)])
def test_serve_modbus_and_stop(maps_dir: Path, signum: int, code: int) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    with serving("--modbus", url, "--time-scale", "2") as proc:
        d = ModbusDriver.from_config({"map": f"{NAME}.modbus.yaml", "url": url,
                                      "time_scale": 2.0}, base_dir=maps_dir)
        with d:
            d.write({"u": 1.0, "gain": 2.0, "start": 1.0})
            y = wait_for(lambda: d.read(["y"])["y"])
            assert 1.9 < y <= 2.0
            # the driver keeps the served machine's time: the scale is the server's
            assert d.address() == f"{url}, device 1, time scale 2"
        proc.send_signal(signum)
        assert proc.wait(10) == code
        # the listener is closed: nothing answers at that address any more
        with pytest.raises(DriverError, match=r"[Cc]onnection refused"):
            ModbusDriver.from_config({"map": f"{NAME}.modbus.yaml", "url": url, "retries": 0},
                                     base_dir=maps_dir).open()


@pytest.mark.timeout(30)
def test_serve_can_over_udp_multicast_across_processes(maps_dir: Path) -> None:
    port = free_port()
    with serving("--can", f"udp_multicast:{DEFAULT_CAN_GROUP},port={port}") as proc:
        d = CanDriver.from_config({"map": f"{NAME}.can.yaml", "bus_options": {"port": port}},
                                  base_dir=maps_dir)
        with d:
            d.write({"u": 1.0, "gain": 2.0, "start": 1.0})
            y = wait_for(lambda: d.read(["y"])["y"])
            assert 1.9 < y <= 2.0
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0


def test_serve_needs_exactly_one_medium() -> None:
    result = CliRunner().invoke(main, ["serve", "nothing-here", "--modbus", "--can"])
    assert result.exit_code == 2
    assert "exactly one of --modbus or --can" in result.output


def test_serve_unknown_machine_is_bad_input() -> None:
    result = CliRunner().invoke(main, ["serve", "no-such-machine", "--modbus"])
    assert result.exit_code == 2
    assert "unknown machine 'no-such-machine'" in result.output


@pytest.mark.timeout(30)
def test_address_in_use_is_one_clear_error() -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    with serving("--modbus", url):
        out = subprocess.run([sys.executable, str(TOY), "serve", NAME, "--modbus", url],
                             capture_output=True, text=True, timeout=20)
    assert out.returncode == 4
    assert f"cannot serve on {url}" in out.stderr
    assert "Traceback" not in out.stderr
