"""``ModbusDriver``: named channels on a Modbus TCP or RTU device (pymodbus' sync clients).

The loop is synchronous, so the sync clients fit: one request at a time, no event loop.
pymodbus' own retries are switched off (``retries=0``) and done here instead, because a
timed-out request may still be answered later and a reused connection would then hand that
stale answer to the next request: after a timeout, a lost connection or an interrupted
request the socket is closed, and the next try reconnects (after a backoff that doubles up
to ``backoff_max``, or at the next request once the retries are spent: a machine that comes
back is found again without reopening the driver). A refused or lost connection and a
timeout raise ``LinkError`` (an outage, which the loop waits out). The worst case of one
request is therefore bounded:
``(retries + 1) * timeout + sum(backoffs)``, never pymodbus' default of about 12 s.

Exception responses are answers, not failures of the medium: they are not retried and
become one ``DriverError`` naming the request's registers and the code's meaning.

A write sends its set of values in as few requests as the map allows: one per run of
adjacent holding registers (function 16; 6 for a lone one-register value, which every
device has) and one per run of adjacent coils (15; 5 for a lone coil). A device applies a
request whole or refuses it whole, so a trial's gains on adjacent registers are never
half-written; what the medium cannot group (a gap, another table) the loop handles by
writing the previous set back when a write fails.
"""

from __future__ import annotations

import functools
import logging
import socket
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from carlatune.drivers.base import Clock, Driver, ScaledClock
from carlatune.drivers.modbus.mapfile import ModbusMap, load_modbus_map
from carlatune.drivers.modbus.registers import Block, Register, parse_map, plan_reads, plan_writes
from carlatune.drivers.modbus.url import ModbusUrl, bus_key, parse_url
from carlatune.drivers.section import Section
from pymodbus.client import ModbusSerialClient, ModbusTcpClient
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException
from pymodbus.framer import FramerType
from pymodbus.pdu import ModbusPDU

from carlatune.errors import DriverError, DriverTimeout, LinkError, ProfileError, UsageError

log = logging.getLogger("carlatune.drivers.modbus")

EXCEPTION_MEANINGS: dict[int, str] = {
    1: "illegal function: the device does not support this request",
    2: "illegal data address: the device has no register at that address",
    3: "illegal data value: the device refused the value",
    4: "device failure: the device could not perform the request",
    5: "acknowledge: the device is busy with a long operation",
    6: "device busy: try again later",
    8: "memory parity error",
    10: "gateway path unavailable",
    11: "gateway target device failed to respond",
}

#: what to check for each code, as the operator can act on it (docs/drivers.md, Exception
#: codes); ``{device_id}`` is the unit the request went to
EXCEPTION_HINTS: dict[int, str] = {
    1: "check the channel's table (holding, input, coil, discrete) against the device's "
       "manual",
    2: "check the map's address and its base: addresses are 0-based, as on the wire (a "
       "manual's register 40001 or 1 is holding 0)",
    3: "check the channel's low and high, type, scale and offset against the device's "
       "manual",
    4: "check device_id ({device_id}): a gateway, or a server holding several units, "
       "answers 4 for a unit it does not have; otherwise the device's own diagnostics say "
       "why",
    8: "the device reports a memory fault: see its diagnostics",
    10: "check device_id ({device_id}) and the gateway's routing: it has no path to that "
        "unit",
    11: "check device_id ({device_id}), and that the device behind the gateway is powered "
        "and wired (serial line, baud rate, parity)",
}

SECTION_KEYS = ("url", "device_id", "timeout", "retries", "backoff", "backoff_max",
                "verify_writes", "time_scale", "map")


def exception_text(code: int, device_id: int) -> str:
    """A device's exception response: the code, what it means, and what to check."""
    text = f"Modbus exception {code} ({EXCEPTION_MEANINGS.get(code, 'unknown code')})"
    hint = EXCEPTION_HINTS.get(code)
    return text if hint is None else f"{text}: {hint.format(device_id=device_id)}"


class ModbusDriver(Driver):
    kind = "modbus"

    def __init__(self, url: ModbusUrl, registers: Mapping[str, Register], *,
                 device_id: int = 1, timeout: float = 0.5, retries: int = 2,
                 backoff: float = 0.1, backoff_max: float = 2.0, verify_writes: bool = False,
                 clock: Clock | None = None,
                 sleeper: Callable[[float], None] = time.sleep) -> None:
        self.url = url
        self.registers = dict(registers)
        self.device_id = device_id
        self.timeout = timeout
        self.retries = retries
        self.backoff = backoff
        self.backoff_max = backoff_max
        self.verify_writes = verify_writes
        self._sleep = sleeper
        super().__init__(
            {n: r.channel() for n, r in self.registers.items() if r.writable},
            {n: r.channel() for n, r in self.registers.items() if r.readable},
            clock=clock)
        self._client: ModbusTcpClient | ModbusSerialClient | None = None
        self._plans: dict[tuple[str, ...], list[Block]] = {}

    # -- configuration --------------------------------------------------------------------
    @classmethod
    def from_config(cls, config: Mapping[str, Any], *, base_dir: Path,
                    seed: int | None = None) -> ModbusDriver:
        """``driver: {modbus: {...}}``; keys documented in docs/drivers.md."""
        s = Section(config, "driver.modbus", SECTION_KEYS)
        if not s.has("map"):
            raise s.error("map", "a register map is required (a file name or a mapping)")
        spec = s.raw("map")
        if isinstance(spec, str):
            device = load_modbus_map(s.file("map", base_dir))
        else:
            device = ModbusMap(parse_map(spec, s.key("map")))
        url_text = s.string("url") if s.has("url") else device.url
        if url_text is None:
            raise s.error("url", "no address: give url (tcp://host:port or rtu:/dev/ttyX) "
                                 "here or in the map file")
        try:
            url = parse_url(url_text, s.key("url"))
        except UsageError as err:
            raise ProfileError(str(err)) from None
        device_id = (s.integer("device_id", low=0, high=255) if s.has("device_id")
                     else device.device_id if device.device_id is not None else 1)
        time_scale = s.number("time_scale", 1.0, positive=True)
        return cls(url, device.registers, device_id=device_id,
                   timeout=s.number("timeout", 0.5, positive=True, high=60.0),
                   retries=s.integer("retries", 2, low=0, high=20),
                   backoff=s.number("backoff", 0.1, low=0.0, high=60.0),
                   backoff_max=s.number("backoff_max", 2.0, low=0.0, high=600.0),
                   verify_writes=s.flag("verify_writes", False),
                   clock=ScaledClock(time_scale) if time_scale != 1.0 else None)

    def address(self) -> str:
        return f"{self.url}, device {self.device_id}{_scale_note(self.clock)}"

    def lock_key(self) -> str:
        return f"modbus {bus_key(self.url)} device {self.device_id}"

    # -- lifecycle --------------------------------------------------------------------------
    def _make_client(self) -> ModbusTcpClient | ModbusSerialClient:
        u = self.url
        if u.scheme == "tcp":
            return ModbusTcpClient(u.host, port=u.port, timeout=self.timeout, retries=0,
                                   reconnect_delay=0)
        return ModbusSerialClient(u.device, framer=FramerType.RTU, baudrate=u.baudrate,
                                  bytesize=u.bytesize, parity=u.parity, stopbits=u.stopbits,
                                  timeout=self.timeout, retries=0, reconnect_delay=0)

    def _open(self) -> None:
        self._client = self._make_client()
        try:
            self._with_retries(f"connecting to {self.url}", self._connect)
        except DriverError:
            self._close()
            raise

    def _close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    def _connect(self) -> None:
        assert self._client is not None
        if self._client.connected:
            return
        if not self._client.connect():
            raise ConnectionException(self._why_not_connected())

    def _why_not_connected(self) -> str:
        """pymodbus only logs why a connect failed; ask the OS once more for the reason."""
        if self.url.scheme != "tcp":
            return f"cannot open serial device {self.url.device}"
        try:
            with socket.create_connection((self.url.host, self.url.port), self.timeout):
                return "connection dropped at once"
        except OSError as err:
            return str(err.strerror or err)

    # -- requests -----------------------------------------------------------------------------
    def _with_retries(self, what: str, request: Callable[[], Any]) -> Any:
        """Run ``request``; on a timeout or lost connection close, back off, reconnect, retry."""
        delay = self.backoff
        for attempt in range(self.retries + 1):
            if attempt:
                self._sleep(delay)
                delay = min(delay * 2, self.backoff_max)
            try:
                self._connect()
                return request()
            except ModbusIOException as err:
                failure: DriverError = DriverTimeout(
                    f"{what}: no answer within {self.timeout:g} s")
                log.debug("%s: %s", what, err)
            except ConnectionException as err:
                failure = LinkError(f"{what}: connection to {self.url} failed: "
                                    f"{_reason(err)}")
            except ModbusException as err:
                failure = DriverError(f"{what}: {_reason(err)}")
            except OSError as err:
                failure = LinkError(f"{what}: {err}")
            except BaseException:
                # interrupted mid-request (a signal): its answer may still come, and must
                # not be taken for the answer to the next request (the restore's)
                self._drop_connection()
                raise
            self._drop_connection()
        attempts = self.retries + 1
        raise type(failure)(f"{failure} ({attempts} attempt{'s' * (attempts > 1)})")

    def _drop_connection(self) -> None:
        if self._client is not None:
            self._client.close()

    def _checked(self, what: str, request: Callable[[], ModbusPDU]) -> ModbusPDU:
        response: ModbusPDU = self._with_retries(what, request)
        if response.isError():
            code = int(getattr(response, "exception_code", 0))
            raise DriverError(f"{what}: {exception_text(code, self.device_id)}")
        return response

    def _read_block(self, block: Block) -> list[int]:
        client = self._client
        assert client is not None
        names = ", ".join(repr(r.name) for r in block.registers)
        what = (f"reading {names} ({block.table} {block.address}"
                f"{f'..{block.address + block.count - 1}' if block.count > 1 else ''})")
        calls: dict[str, Callable[[], ModbusPDU]] = {
            "holding": lambda: client.read_holding_registers(
                block.address, count=block.count, device_id=self.device_id),
            "input": lambda: client.read_input_registers(
                block.address, count=block.count, device_id=self.device_id),
            "coil": lambda: client.read_coils(
                block.address, count=block.count, device_id=self.device_id),
            "discrete": lambda: client.read_discrete_inputs(
                block.address, count=block.count, device_id=self.device_id),
        }
        response = self._checked(what, calls[block.table])
        values = (list(response.bits) if block.table in ("coil", "discrete")
                  else list(response.registers))
        if len(values) < block.count:
            raise DriverError(f"{what}: short answer ({len(values)} of {block.count})")
        return [int(v) for v in values[:block.count]]

    def _read(self, names: Sequence[str]) -> Mapping[str, float]:
        key = tuple(names)
        plan = self._plans.get(key)
        if plan is None:
            plan = self._plans[key] = plan_reads(self.registers[n] for n in dict.fromkeys(key))
        out: dict[str, float] = {}
        for block in plan:
            words = self._read_block(block)
            for reg in block.registers:
                i = reg.address - block.address
                out[reg.name] = reg.decode(words[i:i + reg.size])
        return out

    def reads_back(self, name: str) -> bool:
        reg = self.registers.get(name)
        return reg is not None and reg.writable and reg.readable

    def _read_back(self, names: Sequence[str]) -> Mapping[str, float] | None:
        """What the device holds for written inputs (``Driver.read_back``); None when one of
        them is write-only in the map, so the medium cannot tell."""
        regs = [self.registers[n] for n in dict.fromkeys(names)]
        if not all(r.readable for r in regs):
            return None
        out: dict[str, float] = {}
        for block in plan_reads(regs):
            words = self._read_block(block)
            for reg in block.registers:
                i = reg.address - block.address
                out[reg.name] = reg.decode(words[i:i + reg.size])
        return out

    def _write(self, values: Mapping[str, float]) -> None:
        """Send the set in as few requests as the map allows (``plan_writes``): one per run
        of adjacent registers or coils, so that a device applying each request whole never
        holds part of a set it was sent together."""
        client = self._client
        assert client is not None
        # every value coded before the first request: one that does not fit sends nothing
        words = {name: self.registers[name].encode(value) for name, value in values.items()}
        for block in plan_writes(self.registers[name] for name in values):
            data = [w for reg in block.registers for w in words[reg.name]]
            what = _writing(block, values)
            self._checked(what, functools.partial(self._send_write, client, block, data))
            if self.verify_writes:
                self._verify(block, values, data)

    def _send_write(self, client: ModbusTcpClient | ModbusSerialClient, block: Block,
                    data: list[int]) -> ModbusPDU:
        if block.table == "coil":
            if block.count == 1:  # function 5
                return client.write_coil(block.address, bool(data[0]),
                                         device_id=self.device_id)
            return client.write_coils(block.address, [bool(w) for w in data],  # function 15
                                      device_id=self.device_id)
        if block.count == 1:  # function 6: what every device with writable registers has
            return client.write_register(block.address, data[0], device_id=self.device_id)
        return client.write_registers(block.address, data, device_id=self.device_id)  # 16

    def _verify(self, block: Block, values: Mapping[str, float], data: list[int]) -> None:
        """Read the run back with one request; name every entry whose words differ."""
        back = self._read_block(block)
        wrong: list[str] = []
        for reg in block.registers:
            i = reg.address - block.address
            got = back[i:i + reg.size]
            if got != data[i:i + reg.size]:
                wrong.append(f"{reg.where()} reads back {reg.decode(got):g}, not the "
                             f"{values[reg.name]:g} written")
        if wrong:
            raise DriverError(f"verify after write: {'; '.join(wrong)}")


def _writing(block: Block, values: Mapping[str, float]) -> str:
    """How errors name a write request: a lone entry as ``writing 1.5 to 'kp' (holding 0,
    float32)``, a run as ``writing 1.5 to 'kp', 0.2 to 'ki' (holding 0..3)``."""
    if len(block.registers) == 1:
        reg = block.registers[0]
        return f"writing {values[reg.name]:g} to {reg.where()}"
    names = ", ".join(f"{values[r.name]:g} to {r.name!r}" for r in block.registers)
    return f"writing {names} ({block.table} {block.address}..{block.address + block.count - 1})"


def _scale_note(clock: Clock) -> str:
    scale = clock.scale if isinstance(clock, ScaledClock) else 1.0
    return f", time scale {scale:g}" if scale != 1.0 else ""


def _reason(err: Exception) -> str:
    # pymodbus prefixes its messages with "Modbus Error: [Connection] "; keep the substance
    text = str(err)
    return text.split("] ", 1)[-1] if text.startswith("Modbus Error: [") else text
