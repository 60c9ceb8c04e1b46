"""A simulated plant served as a Modbus TCP or RTU device (pymodbus' async server).

The device's registers follow a register map (the same file the machine's profile uses).
One asyncio task steps the plant on the wall clock: it advances the plant by the steps that
are due, on the inputs as written (latched as each write arrives: drivers/sim/latch.py),
and stores the outputs in the input registers. A client's write that covers a whole input
is checked against the input's limits first and refused with exception 3 (illegal data
value), as a real drive refuses an out-of-range parameter; a write that covers only part of
a value of more than one register (function 6 into half a float32, a function-16 run that
ends inside one) is refused with exception 2 (illegal data address) and changes nothing, so
that no client ever leaves a torn value for the plant to latch.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Callable, Mapping, Sequence

from carlatune.drivers.modbus.mapfile import ModbusMap
from carlatune.drivers.modbus.registers import BIT_TABLES, TABLES, Register
from carlatune.drivers.modbus.url import ModbusUrl
from carlatune.drivers.serve.stepper import Stepper
from carlatune.drivers.sim.latch import InputLatch
from carlatune.drivers.sim.plant import Plant
from pymodbus.constants import ExcCodes
from pymodbus.pdu import ModbusPDU
from pymodbus.server import ModbusBaseServer, ModbusSerialServer, ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from carlatune.errors import DriverError, UsageError

log = logging.getLogger("carlatune.serve")

# function codes -> table, for the requests that write
WRITE_CODES = {5: "coil", 15: "coil", 6: "holding", 16: "holding", 23: "holding"}
READ_CODE = {"holding": 3, "input": 4, "coil": 1, "discrete": 2}


def check_coverage(plant: Plant, registers: Mapping[str, Register]) -> None:
    """Every plant input must be writable and every output readable in the map."""
    for name in plant.inputs:
        reg = registers.get(name)
        if reg is None or not reg.writable:
            raise UsageError(f"register map: plant input {name!r} has no writable register")
    for name in plant.outputs:
        reg = registers.get(name)
        if reg is None or not reg.readable:
            raise UsageError(f"register map: plant output {name!r} has no readable register")


class ModbusPlantDevice:
    """The registers of one served plant, and the stepping that keeps them current."""

    def __init__(self, plant: Plant, modbus_map: ModbusMap, *, time_scale: float = 1.0,
                 seed: int | None = None, device_id: int = 1) -> None:
        check_coverage(plant, modbus_map.registers)
        self.plant = plant
        self.registers = modbus_map.registers
        self.time_scale = time_scale
        self.device_id = device_id
        self.latch = InputLatch(plant.inputs, plant.defaults())
        self.outputs = plant.reset(seed=seed)
        self.steps = 0
        self.server: ModbusBaseServer | None = None

    @property
    def latched(self) -> dict[str, float]:
        """The inputs the plant steps on next."""
        return self.latch.values

    # -- the simulated device -------------------------------------------------------------
    def sim_device(self) -> SimDevice:
        blocks: dict[str, list[SimData]] = {t: [] for t in TABLES}
        initial = {**self.latched, **self.outputs}
        for reg in self.registers.values():
            value = initial.get(reg.name, 0.0)
            words = reg.encode(max(min(value, reg.high), reg.low))
            if reg.table in BIT_TABLES:
                blocks[reg.table].append(SimData(reg.address, values=[bool(words[0])],
                                                 datatype=DataType.BITS))
            else:
                blocks[reg.table].append(SimData(reg.address, values=words,
                                                 datatype=DataType.REGISTERS))
        # pymodbus needs every table non-empty: an unmapped table gets one invalid entry far
        # from address 0 so that every request to it is an illegal-address exception
        for table in ("holding", "input"):
            if not blocks[table]:
                blocks[table].append(SimData(65535, datatype=DataType.INVALID))
        for table in BIT_TABLES:
            if not blocks[table]:
                blocks[table].append(SimData(65520, values=[False], datatype=DataType.BITS))
        return SimDevice(self.device_id, simdata=(blocks["coil"], blocks["discrete"],
                                                  blocks["holding"], blocks["input"]),
                         action=self._action)

    async def _action(self, function_code: int, start_address: int, address: int, count: int,
                      current: list[int], set_values: list[int] | list[bool] | None
                      ) -> ExcCodes | None:
        table = WRITE_CODES.get(function_code)
        if table is None or not set_values:
            return None
        torn = self._torn(table, address, count)
        if torn is not None:
            # half a float (one word of two) is no value: a drive refuses it whole
            log.info("refused write of %d register(s) at %s %d: covers part of %s", count,
                     table, address, torn.where())
            return ExcCodes.ILLEGAL_ADDRESS
        proposed = list(current)
        first = address - start_address
        proposed[first:first + len(set_values)] = [int(v) for v in set_values]
        written: dict[str, float] = {}
        for reg in self.registers.values():
            covered = address <= reg.address and reg.address + reg.size <= address + count
            if reg.table != table or not covered or reg.name not in self.plant.inputs:
                continue
            i = reg.address - start_address
            value = reg.decode(proposed[i:i + reg.size])
            if not reg.admits(value):
                log.info("refused write of %g to %s", value, reg.where())
                return ExcCodes.ILLEGAL_VALUE
            written[reg.name] = value
        # the plant steps on what the latch holds, set here before the store is: a value
        # replaced before the plant stepped on it (a start pulse shorter than the stepping's
        # latency, on a busy computer) gets one step first (drivers/sim/latch.py)
        before = self.latch.write(written)
        if before is not None:
            self.outputs = self.plant.step(before)
            self.steps += 1
        return None

    def _torn(self, table: str, address: int, count: int) -> Register | None:
        """The first value of more than one register a write to ``count`` registers from
        ``address`` would cover only in part (None: it covers each whole or not at all)."""
        end = address + count
        for reg in self.registers.values():
            if reg.table != table or reg.size < 2:
                continue
            overlaps = reg.address < end and address < reg.address + reg.size
            covered = address <= reg.address and reg.address + reg.size <= end
            if overlaps and not covered:
                return reg
        return None

    def step(self, n: int) -> None:
        """Step the plant ``n`` times on the latched inputs."""
        for _ in range(n):
            self.outputs = self.plant.step(self.latch.values)
        if n:
            self.latch.stepped()
        self.steps += n

    # -- stepping -----------------------------------------------------------------------------
    async def _set(self, reg: Register, words: Sequence[int]) -> None:
        assert self.server is not None
        values: list[int] | list[bool] = ([bool(w) for w in words] if reg.table in BIT_TABLES
                                          else list(words))
        await self.server.async_setValues(self.device_id, READ_CODE[reg.table], reg.address,
                                          values)

    async def _store_outputs(self) -> None:
        for name, value in self.outputs.items():
            reg = self.registers.get(name)
            if reg is None or name in self.plant.inputs:
                continue
            clipped = max(min(value, reg.high), reg.low) if math.isfinite(value) else reg.low
            await self._set(reg, reg.encode(clipped))

    async def run_steps(self, stop: asyncio.Event,
                        clock: Callable[[], float] | None = None) -> None:
        loop = asyncio.get_running_loop()
        now = clock or loop.time
        stepper = Stepper(self.plant.dt, self.time_scale, now())
        while not stop.is_set():
            n = stepper.due(now())
            if n:
                self.step(n)
                await self._store_outputs()
            delay = max(stepper.next_time() - now(), 0.0)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), timeout=delay)


#: pymodbus' ``trace_pdu``: called with (sending, pdu) for every request received
#: (``sending`` False) and answer sent; returns the pdu to use
PduTrace = Callable[[bool, ModbusPDU], ModbusPDU]


def make_server(device: ModbusPlantDevice, url: ModbusUrl, *,
                trace_pdu: PduTrace | None = None) -> ModbusBaseServer:
    """Create the pymodbus server (inside the running event loop, as pymodbus requires)."""
    sim = device.sim_device()
    if url.scheme == "tcp":
        return ModbusTcpServer(sim, address=(url.host, url.port), trace_pdu=trace_pdu)
    return ModbusSerialServer(sim, port=url.device, baudrate=url.baudrate,
                              bytesize=url.bytesize, parity=url.parity, stopbits=url.stopbits,
                              trace_pdu=trace_pdu)


async def serve_modbus(device: ModbusPlantDevice, url: ModbusUrl, stop: asyncio.Event,
                       on_ready: Callable[[], None] | None = None, *,
                       trace_pdu: PduTrace | None = None) -> None:
    """Serve until ``stop`` is set; then close the listener and return. ``trace_pdu`` sees
    every request as it arrives (to count requests and their function codes)."""
    server = make_server(device, url, trace_pdu=trace_pdu)
    device.server = server
    try:
        await server.serve_forever(background=True)
    except RuntimeError as err:
        raise DriverError(f"cannot serve on {url}: the address is in use or cannot be "
                          f"opened") from err
    stepping = asyncio.create_task(device.run_steps(stop))
    if on_ready is not None:
        on_ready()
    try:
        await stop.wait()
    finally:
        stop.set()
        await stepping
        await server.shutdown()
