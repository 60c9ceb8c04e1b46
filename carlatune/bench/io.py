"""``carlatune bench io``: sampling over Modbus TCP on loopback through ``ModbusDriver``.

A device with four input registers is served by pymodbus in a separate process (so it does
not share the interpreter lock with the loop being measured). Two measurements in one run:

* paced sampling at each rate: every read of the four registers is scheduled on a fixed
  grid (``t0 + k / rate``) and paced with the driver's clock, as the tuning loop samples;
  reported are the sustained rate, the jitter (start of a read minus its slot: p50, p99,
  max) and the slots missed by more than one period;
* overhead: back-to-back reads through the driver against a bare pymodbus client reading
  the same registers, in alternating rounds; the ratio of the medians per read.
"""

from __future__ import annotations

import json
import logging
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import click
import numpy as np

from carlatune.clitypes import POSITIVE

SERVER = """
import asyncio, logging, sys
from pymodbus.server import ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice
logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
async def main():
    blocks = ([SimData(65520, values=[False], datatype=DataType.BITS)],
              [SimData(65520, values=[False], datatype=DataType.BITS)],
              [SimData(65535, datatype=DataType.INVALID)],
              [SimData(0, values=[100, 200, 300, 400], datatype=DataType.REGISTERS)])
    server = ModbusTcpServer(SimDevice(1, simdata=blocks), address=("127.0.0.1", int(sys.argv[1])))
    await server.serve_forever(background=True)
    print("ready", flush=True)
    await asyncio.get_running_loop().run_in_executor(None, sys.stdin.read)
    await server.shutdown()
asyncio.run(main())
"""

CHANNELS = {f"r{i}": {"table": "input", "address": i, "type": "int16", "scale": 0.1}
            for i in range(4)}


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def paced(read: Callable[[], Any], now: Callable[[], float], sleep: Callable[[float], None],
          rate: float, duration: float) -> dict[str, float]:
    period = 1.0 / rate
    n = max(int(duration * rate), 2)
    lateness = np.empty(n)
    t0 = now() + period
    for k in range(n):
        slot = t0 + k * period
        wait = slot - now()
        if wait > 0:
            sleep(wait)
        lateness[k] = now() - slot
        read()
    # reads started per second, from the first start to the last
    span = (n - 1) * period + lateness[-1] - lateness[0]
    return {"rate_hz": rate, "reads": n, "sustained_hz": (n - 1) / span if n > 1 else 0.0,
            "jitter_p50_ms": float(np.percentile(lateness, 50) * 1e3),
            "jitter_p99_ms": float(np.percentile(lateness, 99) * 1e3),
            "jitter_max_ms": float(lateness.max() * 1e3),
            "missed": int((lateness > period).sum())}


def per_read(read: Callable[[], Any], n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        read()
    return (time.perf_counter() - t0) / n


@click.command("io", help=__doc__.split("\n\n")[0])
@click.option("--rates", default="100,200,500", show_default=True,
              help="Sampling rates to pace, Hz, comma-separated.")
@click.option("--duration", type=POSITIVE, default=3.0, show_default=True,
              help="Seconds of paced sampling per rate.")
@click.option("--rounds", type=click.IntRange(1), default=7, show_default=True,
              help="Alternating rounds of the overhead measurement.")
@click.option("--reads", type=click.IntRange(1), default=300, show_default=True,
              help="Back-to-back reads per round and method.")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
def command(rates: str, duration: float, rounds: int, reads: int, as_json: bool) -> None:
    from pymodbus.client import ModbusTcpClient

    from carlatune.drivers.modbus.driver import ModbusDriver
    from carlatune.drivers.modbus.registers import parse_map
    from carlatune.drivers.modbus.url import parse_url
    from carlatune.errors import UsageError

    try:
        rate_list = [float(r) for r in rates.split(",") if r.strip()]
    except ValueError:
        raise UsageError(f"--rates: expected numbers separated by commas, got {rates!r}") from None
    if not rate_list or min(rate_list) <= 0:
        raise UsageError(f"--rates: rates must be > 0, got {rates!r}")
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
    port = _free_port()
    server = subprocess.Popen([sys.executable, "-c", SERVER, str(port)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert server.stdout is not None
        if server.stdout.readline().strip() != "ready":
            raise click.ClickException("the benchmark's Modbus server did not start")
        url = parse_url(f"tcp://127.0.0.1:{port}")
        driver = ModbusDriver(url, parse_map(CHANNELS, "bench"), timeout=0.5, retries=0)
        bare = ModbusTcpClient("127.0.0.1", port=port, timeout=0.5, retries=0)
        bare.connect()
        names = list(CHANNELS)
        with driver:
            def through_driver() -> Any:
                return driver.read(names)

            def bare_client() -> Any:
                return bare.read_input_registers(0, count=4, device_id=1).registers

            assert through_driver() == {"r0": 10.0, "r1": 20.0, "r2": 30.0, "r3": 40.0}
            assert bare_client() == [100, 200, 300, 400]
            per_read(through_driver, 100)
            per_read(bare_client, 100)  # warm both paths
            d_times, b_times = [], []
            for _ in range(rounds):
                d_times.append(per_read(through_driver, reads))
                b_times.append(per_read(bare_client, reads))
            pacing = [paced(through_driver, driver.clock.now, driver.clock.sleep, r, duration)
                      for r in rate_list]
        bare.close()
    finally:
        if server.stdin is not None:
            server.stdin.close()
        try:
            server.wait(5)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait(5)
    driver_us = statistics.median(d_times) * 1e6
    bare_us = statistics.median(b_times) * 1e6
    result = {"pacing": pacing,
              "overhead": {"driver_us_per_read": driver_us, "bare_us_per_read": bare_us,
                           "ratio": driver_us / bare_us, "rounds": rounds,
                           "reads_per_round": reads}}
    if as_json:
        click.echo(json.dumps(result, indent=2))
        return
    click.echo("Paced reads of 4 input registers over Modbus TCP (loopback), via ModbusDriver")
    click.echo(f"{'rate Hz':>8} {'reads':>6} {'sustained Hz':>13} {'jitter p50 ms':>14} "
               f"{'p99 ms':>7} {'max ms':>7} {'missed':>7}")
    for p in pacing:
        click.echo(f"{p['rate_hz']:>8g} {p['reads']:>6d} {p['sustained_hz']:>13.1f} "
                   f"{p['jitter_p50_ms']:>14.3f} {p['jitter_p99_ms']:>7.3f} "
                   f"{p['jitter_max_ms']:>7.3f} {p['missed']:>7d}")
    click.echo("")
    click.echo(f"Per read, median of {rounds} alternating rounds of {reads}:")
    click.echo(f"  ModbusDriver.read   {driver_us:8.1f} us")
    click.echo(f"  bare pymodbus       {bare_us:8.1f} us")
    click.echo(f"  overhead ratio      {driver_us / bare_us:8.2f} x")
