"""A third-party Modbus TCP drive for the test suite: a PID loop around a tank level, built
on pymodbus' server API alone (nothing of carlatune's), so that carlatune's safety promises
are checked against a device whose register layout and behaviour carlatune did not make.

The device, as its (imaginary) manual would say:

- holding registers, float32 in CDAB word order (least significant word first, each word
  big-endian): ``kp`` 0-1, ``ki`` 2-3, ``kd`` 4-5, the set-point ``sp`` 6-7; ``mode`` 8
  (uint16: 1 automatic, 0 manual, the output held where it is). A write outside a
  register's range (``LIMITS``) is refused with exception 3 and changes nothing.
- input registers, int16 in hundredths: the level ``pv`` 0 and the controller output ``u`` 1.
- inside, a parallel PID with derivative on the measurement, output limits 0-100 % and
  anti-windup (no integration while the output is saturated in the error's direction)
  around a first-order-plus-dead-time process (gain 2, time constant 5 s, dead time 0.5 s),
  stepped every ``dt`` machine seconds on the wall clock times ``time_scale``, reading the
  registers at each step: a new gain takes effect at the next step.
- with a state file, the holding registers are saved on every accepted write and loaded at
  start, so a drive killed and started again keeps what was written to it.

For the tests it also offers what a real drive would not: the holding registers read from
the server side (:meth:`Drive.holding`), every request it answered in order
(:attr:`Drive.requests`), write requests refused on demand (:meth:`Drive.refuse_writes`),
answers delayed (:attr:`Drive.stall`) and an offset added to the measurement
(:attr:`Drive.sensor_offset`).

Run it in a thread (:func:`running`) or as a process that can be killed::

    python tests/thirdparty_drive.py --port 5020 --state drive.json --time-scale 20

The process prints ``listening on tcp://HOST:PORT`` once it accepts connections; SIGTERM and
SIGINT stop it.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import os
import signal
import struct
import sys
import threading
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from pymodbus.constants import ExcCodes
from pymodbus.server import ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

#: the operator's settings: what the drive holds before anybody tunes it
OPERATOR: dict[str, float] = {"kp": 1.2, "ki": 0.15, "kd": 0.1, "sp": 45.0, "mode": 1.0}
#: holding register of each float32 (two words, CDAB)
FLOATS: dict[str, int] = {"kp": 0, "ki": 2, "kd": 4, "sp": 6}
MODE = 8
HOLDING_COUNT = 9
#: input register of each int16 reading, in hundredths
READINGS: dict[str, int] = {"pv": 0, "u": 1}
LIMITS: dict[str, tuple[float, float]] = {"kp": (0.0, 100.0), "ki": (0.0, 10.0),
                                          "kd": (0.0, 100.0), "sp": (0.0, 100.0),
                                          "mode": (0.0, 1.0)}
U_MIN, U_MAX = 0.0, 100.0
DEVICE_ID = 1

READ_HOLDING, READ_INPUT, WRITE_ONE, WRITE_MANY = 3, 4, 6, 16
#: requests the drive has no use for (bits, read/write in one): exception 1
UNSUPPORTED = {1, 2, 5, 15, 22, 23}


# -- encoding (as the manual says, written apart from carlatune's register code) ------------
def float_words(value: float) -> list[int]:
    """float32 as two words, least significant word first (CDAB)."""
    high, low = struct.unpack(">HH", struct.pack(">f", value))
    return [low, high]


def words_float(words: Sequence[int]) -> float:
    low, high = words
    value: float = struct.unpack(">f", struct.pack(">HH", high, low))[0]
    return value


def hundredths(value: float) -> int:
    """An int16 register in hundredths, two's complement, clipped to what it can hold."""
    raw = max(-32768, min(32767, round(value * 100)))
    return raw & 0xFFFF


def decode_holding(words: Sequence[int]) -> dict[str, float]:
    values = {name: words_float(words[a:a + 2]) for name, a in FLOATS.items()}
    values["mode"] = float(words[MODE])
    return values


def encode_holding(values: dict[str, float]) -> list[int]:
    words = [0] * HOLDING_COUNT
    for name, address in FLOATS.items():
        words[address:address + 2] = float_words(values[name])
    words[MODE] = int(values["mode"])
    return words


# -- the loop inside ------------------------------------------------------------------------
@dataclass
class Loop:
    """A parallel PID (derivative on the measurement, clamped output, conditional
    integration) around a first-order-plus-dead-time process, in discrete steps of ``dt``."""

    gain: float = 2.0
    time_constant: float = 5.0
    dead_time: float = 0.5
    dt: float = 0.1
    pv: float = 0.0
    u: float = 0.0
    integral: float = 0.0
    _line: list[float] = field(default_factory=list)
    _last_measured: float | None = None

    def settle_at(self, sp: float) -> None:
        """At rest on the set-point, as if the loop had held it for long."""
        self.u = min(U_MAX, max(U_MIN, sp / self.gain))
        self.pv = self.gain * self.u
        self.integral = self.u
        self._line = [self.u] * max(1, round(self.dead_time / self.dt))
        self._last_measured = None

    def step(self, kp: float, ki: float, kd: float, sp: float, automatic: bool,
             offset: float = 0.0) -> None:
        measured = self.pv + offset
        if automatic:
            error = sp - measured
            slope = (0.0 if self._last_measured is None
                     else (measured - self._last_measured) / self.dt)
            wanted = kp * error + self.integral - kd * slope
            self.u = min(U_MAX, max(U_MIN, wanted))
            saturated = (wanted > U_MAX and error > 0) or (wanted < U_MIN and error < 0)
            if not saturated:
                self.integral = min(U_MAX, max(U_MIN, self.integral + ki * error * self.dt))
        else:
            self.integral = self.u  # bumpless back to automatic
        self._last_measured = measured
        self._line.append(self.u)
        delayed = self._line.pop(0)
        decay = math.exp(-self.dt / self.time_constant)
        self.pv = self.gain * delayed + (self.pv - self.gain * delayed) * decay


# -- the device -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Request:
    """One request as the drive answered it: ``holding`` is what the holding registers held
    once it was answered (after the write, for an accepted write)."""

    function: int
    address: int
    count: int
    answer: str  # "ok", or the exception's name
    holding: dict[str, float]

    @property
    def is_write(self) -> bool:
        return self.function in (WRITE_ONE, WRITE_MANY)

    def covers(self, name: str) -> bool:
        first = FLOATS.get(name, MODE)
        return self.address <= first < self.address + self.count


@dataclass
class _Refusal:
    covering: str | None
    after: int
    count: int


class Drive:
    """The drive's registers and loop; serve it with :func:`running` or :func:`main`."""

    def __init__(self, *, state: Path | None = None, time_scale: float = 1.0,
                 dt: float = 0.1) -> None:
        if not time_scale > 0:
            raise ValueError(f"time scale must be > 0, got {time_scale}")
        self.state = state
        self.time_scale = time_scale
        self._lock = threading.Lock()
        held = dict(OPERATOR)
        if state is not None and state.is_file():
            held = {**held, **json.loads(state.read_text())["holding"]}
        self._holding = encode_holding(held)
        self.loop = Loop(dt=dt)
        self.loop.settle_at(decode_holding(self._holding)["sp"])
        self.requests: list[Request] = []
        #: seconds every answer is held back (a drive whose processor is overloaded)
        self.stall = 0.0
        #: added to the level before the controller and the input register see it
        self.sensor_offset = 0.0
        self._refusal: _Refusal | None = None
        if state is not None:
            self._save()

    # -- the server side's view -------------------------------------------------------------
    def holding(self) -> dict[str, float]:
        """Every holding register, decoded, as the drive holds it now."""
        with self._lock:
            return decode_holding(self._holding)

    def readings(self) -> dict[str, float]:
        """The level and the controller output, as the input registers report them."""
        with self._lock:
            return self._readings()

    def _readings(self) -> dict[str, float]:
        return {"pv": self.loop.pv + self.sensor_offset, "u": self.loop.u}

    def refuse_writes(self, count: int = 1, *, covering: str | None = None,
                      after: int = 0) -> None:
        """Of the coming write requests (those that cover the first register of
        ``covering``, when given), let ``after`` through and answer the ``count`` after them
        with exception 4, device failure, changing nothing. Replaces an earlier call's."""
        with self._lock:
            self._refusal = _Refusal(covering, after, count)

    def writes(self) -> list[Request]:
        with self._lock:
            return [r for r in self.requests if r.is_write]

    # -- stepping -----------------------------------------------------------------------------
    def step(self) -> None:
        with self._lock:
            held = decode_holding(self._holding)
            self.loop.step(held["kp"], held["ki"], held["kd"], held["sp"],
                           held["mode"] >= 1, self.sensor_offset)

    async def run_steps(self, stop: asyncio.Event) -> None:
        """Step at ``dt`` machine seconds on the wall clock; a stall of more than 100 steps
        is dropped, not replayed."""
        clock = asyncio.get_running_loop().time
        period = self.loop.dt / self.time_scale
        origin, done = clock(), 0
        while not stop.is_set():
            due = int((clock() - origin) / period) - done
            if due > 100:
                origin += (due - 100) * period
                due = 100
            for _ in range(max(due, 0)):
                self.step()
            done += max(due, 0)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(),
                                       max(origin + (done + 1) * period - clock(), 0.0))

    # -- answering requests ---------------------------------------------------------------------
    async def answer(self, function: int, start: int, address: int, count: int,
                     registers: list[int], values: list[int] | list[bool] | None
                     ) -> ExcCodes | None:
        """pymodbus' device action: runs before each request is carried out, on the
        register block of the request's table (``registers[0]`` is address ``start``)."""
        if function == WRITE_ONE and values is None:
            # pymodbus reads the register back to echo a single write: part of that write
            with self._lock:
                registers[:HOLDING_COUNT] = self._holding
            return None
        if self.stall > 0:
            await asyncio.sleep(self.stall)
        with self._lock:
            code = self._answer(function, start, address, count, registers, values)
            self.requests.append(Request(function, address, count,
                                         "ok" if code is None else code.name,
                                         decode_holding(self._holding)))
        if code is None and function in (WRITE_ONE, WRITE_MANY):
            self._save()
        return code

    def _answer(self, function: int, start: int, address: int, count: int,
                registers: list[int], values: list[int] | list[bool] | None
                ) -> ExcCodes | None:
        if function in UNSUPPORTED:
            return ExcCodes.ILLEGAL_FUNCTION
        assert start == 0  # both register blocks begin at address 0 (sim_device)
        if function == READ_INPUT:
            readings = self._readings()
            words = [0] * len(READINGS)
            for name, a in READINGS.items():
                words[a] = hundredths(readings[name])
            registers[:len(words)] = words
            return None
        if function == READ_HOLDING:
            registers[:HOLDING_COUNT] = self._holding
            return None
        assert values is not None
        proposed = list(self._holding)
        proposed[address:address + len(values)] = [int(v) for v in values]
        held = decode_holding(proposed)
        for name, (low, high) in LIMITS.items():
            if not (math.isfinite(held[name]) and low <= held[name] <= high):
                return ExcCodes.ILLEGAL_VALUE
        rule = self._refusal
        if rule is not None and (rule.covering is None or
                                 Request(function, address, count, "", {}).covers(rule.covering)):
            if rule.after:
                rule.after -= 1
            else:
                rule.count -= 1
                if rule.count <= 0:
                    self._refusal = None
                return ExcCodes.DEVICE_FAILURE
        self._holding = proposed
        registers[:HOLDING_COUNT] = proposed
        return None

    def _save(self) -> None:
        """The state file, replaced whole: a kill never leaves half of one."""
        if self.state is None:
            return
        with self._lock:
            text = json.dumps({"holding": decode_holding(self._holding)})
        tmp = self.state.with_name(self.state.name + ".tmp")
        tmp.write_text(text)
        os.replace(tmp, self.state)

    def sim_device(self) -> SimDevice:
        holding = [SimData(0, values=list(self._holding), datatype=DataType.REGISTERS)]
        inputs = [SimData(0, values=[0] * len(READINGS), datatype=DataType.REGISTERS)]
        # pymodbus wants each bit table non-empty; the action refuses every bit request
        bits = [SimData(0, values=[False] * 16, datatype=DataType.BITS)]
        return SimDevice(DEVICE_ID, simdata=(bits, list(bits), holding, inputs),
                         action=self.answer)


async def serve(drive: Drive, host: str, port: int, stop: asyncio.Event,
                ready: threading.Event | None = None) -> None:
    """Answer on ``host:port`` and step the loop until ``stop`` is set."""
    server = ModbusTcpServer(drive.sim_device(), address=(host, port))
    await server.serve_forever(background=True)
    stepping = asyncio.create_task(drive.run_steps(stop))
    if ready is not None:
        ready.set()
    try:
        await stop.wait()
    finally:
        stop.set()
        await stepping
        await server.shutdown()


@contextlib.contextmanager
def running(port: int, *, host: str = "127.0.0.1", state: Path | None = None,
            time_scale: float = 20.0, dt: float = 0.1) -> Iterator[Drive]:
    """A drive answering on ``host:port`` from a thread of this process, until the block
    ends."""
    drive = Drive(state=state, time_scale=time_scale, dt=dt)
    ready = threading.Event()
    loop = asyncio.new_event_loop()
    stop: asyncio.Event | None = None
    failure: list[BaseException] = []

    def main_thread() -> None:
        nonlocal stop

        async def go() -> None:
            nonlocal stop
            stop = asyncio.Event()
            await serve(drive, host, port, stop, ready)

        try:
            loop.run_until_complete(go())
        except BaseException as err:  # handed to the test's thread
            failure.append(err)
            ready.set()
        finally:
            loop.close()

    thread = threading.Thread(target=main_thread, name=f"drive:{port}", daemon=True)
    thread.start()
    ready.wait(30)
    if failure:
        raise RuntimeError(f"the drive did not start on {host}:{port}: {failure[0]}")
    try:
        yield drive
    finally:
        if stop is not None:
            loop.call_soon_threadsafe(stop.set)
        thread.join(30)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--state", type=Path, default=None,
                        help="JSON file keeping the holding registers across restarts")
    parser.add_argument("--time-scale", type=float, default=1.0)
    parser.add_argument("--dt", type=float, default=0.1)
    args = parser.parse_args(argv)
    drive = Drive(state=args.state, time_scale=args.time_scale, dt=args.dt)

    async def go() -> None:
        stop = asyncio.Event()
        ready = threading.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, stop.set)
        task = asyncio.create_task(serve(drive, args.host, args.port, stop, ready))
        while not ready.is_set() and not task.done():
            await asyncio.sleep(0.01)
        if ready.is_set():
            print(f"listening on tcp://{args.host}:{args.port}", flush=True)
        await task

    try:
        asyncio.run(go())
    except RuntimeError as err:
        print(f"thirdparty_drive: {err}", file=sys.stderr)
        return 4
    return 0


if __name__ == "__main__":
    sys.exit(main())
