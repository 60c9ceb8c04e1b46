"""Modbus RTU through a socat pty pair: the toy plant served on one end, the driver on the other."""

from __future__ import annotations

import os
import select
import shutil
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from carlatune.drivers.modbus.driver import ModbusDriver

from carlatune.errors import DriverTimeout
from tests import served
from tests.toy_plant import ServedModbus

SOCAT = shutil.which("socat")
pytestmark = pytest.mark.skipif(SOCAT is None, reason="socat is not installed (.ci/run "
                                                      "installs it): no pty pair for RTU")


@pytest.fixture
def pty_pair(tmp_path: Path) -> Iterator[tuple[Path, Path]]:
    with served.pty_pair(tmp_path) as pair:
        yield pair


def rtu_driver(tty: Path, tmp_path: Path, text: str, **keys: object) -> ModbusDriver:
    (tmp_path / "toy.yaml").write_text(text)
    return ModbusDriver.from_config({"map": "toy.yaml", "url": f"rtu:{tty}?baudrate=115200",
                                     "timeout": 0.3, "retries": 1, "backoff": 0.0, **keys},
                                    base_dir=tmp_path)


@pytest.mark.timeout(30)
def test_rtu_round_trip(pty_pair: tuple[Path, Path], tmp_path: Path) -> None:
    a, b = pty_pair
    with ServedModbus(f"rtu:{a}?baudrate=115200") as srv, \
            rtu_driver(b, tmp_path, srv.map_text, verify_writes=True) as d:
        d.write({"u": 1.0, "gain": 2.0, "start": 1.0})
        deadline = time.monotonic() + 5
        while d.read(["y"])["y"] < 1.9 and time.monotonic() < deadline:
            time.sleep(0.02)
        values = d.read(["y", "gain"])
        assert 1.9 < values["y"] <= 2.0 and values["gain"] == 2.0


def line_bytes(fd: int, at_least: int, limit: float = 10.0) -> bytes:
    """What arrived at our end of the pty pair: at least ``at_least`` bytes (waiting for
    them up to ``limit`` s, a bound only a hung relay reaches), then whatever else is there."""
    got = b""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.05 if len(got) < at_least else 0.2)
        if ready:
            got += os.read(fd, 1024)
        elif len(got) >= at_least:
            return got
    pytest.fail(f"{len(got)} bytes reached the far end of the line, not {at_least}")


@pytest.mark.timeout(30)
def test_rtu_silent_line_times_out(pty_pair: tuple[Path, Path], tmp_path: Path) -> None:
    a, b = pty_pair  # nothing serves the other end; we listen there
    far = os.open(a, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        text = "channels:\n  y: {table: input, address: 0, type: float32}\n"
        with rtu_driver(b, tmp_path, text) as d, pytest.raises(
                DriverTimeout, match=r"reading 'y' \(input 0\.\.1\): no answer within 0.3 s "
                                     r"\(2 attempts\)$"):
            d.read()
        sent = line_bytes(far, 16)
    finally:
        os.close(far)
    # retries + 1 requests and no more (pymodbus did not retry on its own): device 1,
    # function 4 (read input registers), address 0, 2 registers, and the CRC
    request = bytes([1, 4, 0, 0, 0, 2])
    assert len(sent) == 16 and sent[:8] == sent[8:] and sent[:6] == request, sent.hex()
