"""Register maps: where each channel lives on a Modbus device and how its value is coded.

A map entry names a table (holding, input, coil, discrete), an address (0-based, as on
the wire), a type, an affine scale (``value = raw * scale + offset``) and the order of the
words and of the bytes within each word. Both orders are explicit because tools disagree
on the default (pymodbus: big words; mbpoll: little). Maps are checked when loaded: an
entry that overlaps another, or limits that do not fit the register, are one clear error.
"""

from __future__ import annotations

import itertools
import math
import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from carlatune.drivers.base import Channel
from carlatune.drivers.section import Place, Section, place_of

from carlatune.errors import DriverError

TABLES = ("holding", "input", "coil", "discrete")
BIT_TABLES = frozenset({"coil", "discrete"})
WRITABLE_TABLES = frozenset({"holding", "coil"})
ORDERS = ("big", "little")
ACCESS = ("r", "w", "rw")

# type -> (struct code, registers, raw low, raw high); floats have no integer bounds
TYPES: dict[str, tuple[str, int, float, float]] = {
    "int16": ("h", 1, -(2**15), 2**15 - 1),
    "uint16": ("H", 1, 0, 2**16 - 1),
    "int32": ("i", 2, -(2**31), 2**31 - 1),
    "uint32": ("I", 2, 0, 2**32 - 1),
    "float32": ("f", 2, -3.4028234663852886e38, 3.4028234663852886e38),
    "float64": ("d", 4, -math.inf, math.inf),
    "bool": ("H", 1, 0, 1),
}
FLOAT_TYPES = frozenset({"float32", "float64"})
ENTRY_KEYS = ("table", "address", "type", "scale", "offset", "word_order", "byte_order",
              "unit", "low", "high", "access", "description")


@dataclass(frozen=True)
class Register:
    """One channel's place on the device and its coding."""

    name: str
    table: str
    address: int
    type: str = "float32"
    scale: float = 1.0
    offset: float = 0.0
    word_order: Literal["big", "little"] = "big"
    byte_order: Literal["big", "little"] = "big"
    unit: str = ""
    low: float = -math.inf
    high: float = math.inf
    access: str = "r"
    description: str = ""

    @property
    def size(self) -> int:
        """Addresses taken: registers for register tables, one bit for coil/discrete."""
        return 1 if self.table in BIT_TABLES else TYPES[self.type][1]

    @property
    def readable(self) -> bool:
        return "r" in self.access

    @property
    def writable(self) -> bool:
        return "w" in self.access

    def where(self) -> str:
        """How errors name the register: ``'kp' (holding 0, float32)``."""
        return f"{self.name!r} ({self.table} {self.address}, {self.type})"

    def admits(self, value: float) -> bool:
        """Within the limits, as the register can hold them: a float32 limit of 0.1 is
        stored as 0.10000000149, and a written 0.1 must still be accepted."""
        if not math.isfinite(value):
            return False
        low, high = self.low, self.high
        if self.type == "float32":
            low, high = (_f32(x) for x in (low, high))
        return low <= value <= high

    def channel(self) -> Channel:
        return Channel(self.name, unit=self.unit, low=self.low, high=self.high,
                       description=self.description)

    # -- coding ---------------------------------------------------------------------------
    def to_raw(self, value: float) -> float | int:
        """Engineering value -> the number stored (before packing); refuses what won't fit."""
        raw = (value - self.offset) / self.scale
        _, _, low, high = TYPES[self.type]
        if self.type not in FLOAT_TYPES:
            raw = round(raw)
        if not low <= raw <= high:
            raise DriverError(f"register {self.where()}: {value:g} does not fit "
                              f"(raw {raw:g} outside [{low:g}, {high:g}])")
        return raw

    def from_raw(self, raw: float) -> float:
        return raw * self.scale + self.offset

    def encode(self, value: float) -> list[int]:
        """Engineering value -> register words (or ``[0|1]`` for a bit table)."""
        raw = self.to_raw(value)
        if self.table in BIT_TABLES:
            return [int(raw != 0)]
        data = struct.pack(">" + TYPES[self.type][0], raw)
        words = [int.from_bytes(data[i:i + 2], self.byte_order)
                 for i in range(0, len(data), 2)]
        return words[::-1] if self.word_order == "little" else words

    def decode(self, words: Sequence[int]) -> float:
        """Register words (or one bit) -> engineering value."""
        if self.table in BIT_TABLES:
            return self.from_raw(1.0 if words[0] else 0.0)
        ordered = list(words)[::-1] if self.word_order == "little" else list(words)
        data = b"".join(int(w).to_bytes(2, self.byte_order) for w in ordered)
        (raw,) = struct.unpack(">" + TYPES[self.type][0], data)
        if self.type == "bool":
            raw = 1.0 if raw else 0.0
        return self.from_raw(float(raw))


def _order(text: str) -> Literal["big", "little"]:
    return "little" if text == "little" else "big"


def _f32(x: float) -> float:
    if not math.isfinite(x) or abs(x) > TYPES["float32"][3]:
        return x
    return float(struct.unpack(">f", struct.pack(">f", x))[0])


def _engineering_range(reg: Register) -> tuple[float, float]:
    _, _, low, high = TYPES[reg.type]
    a, b = reg.from_raw(low), reg.from_raw(high)
    return min(a, b), max(a, b)


def parse_entry(name: str, data: Any, path: str | Place) -> Register:
    """One map entry, checked; ``path`` names it in errors (``driver.modbus.map.kp``, or a
    map file's ``channels.kp`` with its file and line)."""
    s = Section(data, path, ENTRY_KEYS)
    table = s.choice("table", TABLES)
    type_ = s.choice("type", TYPES, "bool" if table in BIT_TABLES else None)
    if table in BIT_TABLES and type_ != "bool":
        raise s.error("type", f"a {table} holds one bit: the type must be bool, not {type_}")
    scale = s.number("scale", 1.0)
    if scale == 0:
        raise s.error("scale", "must not be 0")
    default_access = "rw" if table in WRITABLE_TABLES else "r"
    access = s.choice("access", ACCESS, default_access)
    if "w" in access and table not in WRITABLE_TABLES:
        raise s.error("access", f"a {table} table cannot be written (only holding and coil)")
    reg = Register(name=name, table=table, address=s.integer("address", low=0, high=65535),
                   type=type_, scale=scale, offset=s.number("offset", 0.0),
                   word_order=_order(s.choice("word_order", ORDERS, "big")),
                   byte_order=_order(s.choice("byte_order", ORDERS, "big")),
                   unit=str(s.raw("unit", "")), access=access,
                   description=str(s.raw("description", "")))
    if reg.address + reg.size > 65536:
        raise s.error("address", f"{reg.address} + {reg.size} registers runs past 65535")
    fit_low, fit_high = _engineering_range(reg)
    low = s.number("low") if s.has("low") else fit_low
    high = s.number("high") if s.has("high") else fit_high
    if low > high:
        raise s.error("low", f"low {low:g} is above high {high:g}")
    for key, value in (("low", low), ("high", high)):
        if not fit_low <= value <= fit_high:
            raise s.error(key, f"{value:g} does not fit a {type_} register with scale "
                               f"{scale:g} and offset {reg.offset:g} "
                               f"(fits [{fit_low:g}, {fit_high:g}])")
    return Register(**{**reg.__dict__, "low": low, "high": high})


def check_overlaps(registers: Iterable[Register], path: str | Place) -> None:
    """Two entries sharing an address in one table are a mistake in the map: refuse it."""
    by_table: dict[str, list[Register]] = {}
    for reg in registers:
        by_table.setdefault(reg.table, []).append(reg)
    for table, regs in by_table.items():
        regs.sort(key=lambda r: r.address)
        for a, b in itertools.pairwise(regs):
            if b.address < a.address + a.size:
                raise place_of(path).child(b.name).error(
                    f"{b.where()} overlaps {a.where()}, which takes {table} "
                    f"{a.address}..{a.address + a.size - 1}")


def parse_map(channels: Any, path: str | Place) -> dict[str, Register]:
    """A whole channel map (``{name: entry}``), checked entry by entry and for overlaps."""
    where = place_of(path)
    if not isinstance(channels, Mapping) or not channels:
        raise where.error("expected a non-empty mapping of channel names to registers")
    regs = {str(name): parse_entry(str(name), entry, where.child(str(name)))
            for name, entry in channels.items()}
    check_overlaps(regs.values(), path)
    return regs


def entry_dict(reg: Register) -> dict[str, Any]:
    """The map-file form of an entry (every key explicit, for the shipped maps)."""
    out: dict[str, Any] = {"table": reg.table, "address": reg.address, "type": reg.type,
                           "scale": reg.scale, "offset": reg.offset,
                           "word_order": reg.word_order, "byte_order": reg.byte_order,
                           "unit": reg.unit, "access": reg.access}
    if math.isfinite(reg.low):
        out["low"] = reg.low
    if math.isfinite(reg.high):
        out["high"] = reg.high
    if reg.description:
        out["description"] = reg.description
    return out


@dataclass(frozen=True)
class Block:
    """Adjacent entries of one table, read or written with one request."""

    table: str
    address: int
    count: int
    registers: tuple[Register, ...]


# Modbus limits per request: reads 125 registers or 2000 bits (functions 3, 4, 1, 2);
# writes 123 registers (function 16) or 1968 coils (function 15)
MAX_COUNT = {"holding": 125, "input": 125, "coil": 2000, "discrete": 2000}
MAX_WRITE_COUNT = {"holding": 123, "coil": 1968}


def plan_reads(registers: Iterable[Register]) -> list[Block]:
    """Group entries into as few requests as possible without reading unmapped addresses
    (a device may answer those with an exception)."""
    return _plan(registers, MAX_COUNT)


def plan_writes(registers: Iterable[Register]) -> list[Block]:
    """Group writable entries into runs of adjacent addresses, one write request each, so
    that a set of values lands in as few requests as the map allows. Never across a gap (a
    write to an unmapped address is refused or, worse, lands somewhere); a run longer than
    one request holds is split between entries. Runs come in the order their first entry
    was given, so values in separate runs are sent in the caller's order."""
    given = list(registers)
    position: dict[str, int] = {}
    for i, reg in enumerate(given):
        if reg.table not in MAX_WRITE_COUNT:
            raise DriverError(f"register {reg.where()}: a {reg.table} table cannot be written")
        position.setdefault(reg.name, i)
    blocks = _plan(given, MAX_WRITE_COUNT)
    return sorted(blocks, key=lambda b: min(position[r.name] for r in b.registers))


def _plan(registers: Iterable[Register], limits: Mapping[str, int]) -> list[Block]:
    """Runs of adjacent entries per table (in ``TABLES`` order, by address), each at most
    ``limits[table]`` addresses long; an entry given twice is planned once."""
    blocks: list[Block] = []
    by_table: dict[str, dict[str, Register]] = {}
    for reg in registers:
        by_table.setdefault(reg.table, {})[reg.name] = reg
    for table in TABLES:
        regs = sorted(by_table.get(table, {}).values(), key=lambda r: r.address)
        run: list[Register] = []
        for reg in regs:
            if run:
                start = run[0].address
                end = run[-1].address + run[-1].size
                if reg.address != end or reg.address + reg.size - start > limits[table]:
                    blocks.append(_block(table, run))
                    run = []
            run.append(reg)
        if run:
            blocks.append(_block(table, run))
    return blocks


def _block(table: str, run: list[Register]) -> Block:
    start = run[0].address
    return Block(table, start, run[-1].address + run[-1].size - start, tuple(run))
