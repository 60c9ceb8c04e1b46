"""Register coding (types, scale, word and byte order), map checks and URLs."""

from __future__ import annotations

import math

import pytest
from carlatune.drivers.modbus.registers import (
    Register,
    parse_entry,
    parse_map,
    plan_reads,
    plan_writes,
)
from carlatune.drivers.modbus.url import parse_url
from hypothesis import given
from hypothesis import strategies as st

from carlatune.errors import DriverError, ProfileError, UsageError


def reg(**kw: object) -> Register:
    data = {"table": "holding", "address": 0, "type": "uint16", **kw}
    return parse_entry("x", data, "map.x")


@pytest.mark.parametrize(("word", "byte", "words"), [
    ("big", "big", [0x3F80, 0x0000]),
    ("little", "big", [0x0000, 0x3F80]),
    ("big", "little", [0x803F, 0x0000]),
    ("little", "little", [0x0000, 0x803F]),
])
def test_float32_orders_are_explicit(word: str, byte: str, words: list[int]) -> None:
    r = reg(type="float32", word_order=word, byte_order=byte)
    assert r.encode(1.0) == words
    assert r.decode(words) == 1.0


def test_int32_and_scale() -> None:
    r = reg(type="int32", scale=0.01, offset=-5.0)
    # (-4.0 - -5.0) / 0.01 = 100 = 0x00000064
    assert r.encode(-4.0) == [0x0000, 0x0064]
    assert r.decode([0xFFFF, 0xFFFF]) == pytest.approx(-5.01)


@given(st.sampled_from(["int16", "uint16", "int32", "uint32", "float64"]),
       st.floats(0, 1), st.sampled_from(["big", "little"]), st.sampled_from(["big", "little"]))
def test_round_trip_within_limits(type_: str, frac: float, word: str, byte: str) -> None:
    r = reg(type=type_, scale=0.5, word_order=word, byte_order=byte)
    value = r.low + frac * (r.high - r.low) if math.isfinite(r.high - r.low) else frac * 1e6
    back = r.decode(r.encode(value))
    tolerance = 0.0 if type_ == "float64" else r.scale / 2
    assert abs(back - value) <= tolerance + 1e-9 * abs(value)


def test_a_value_that_does_not_fit_its_register_is_refused() -> None:
    with pytest.raises(ProfileError, match=r"map\.x\.high: 70000 does not fit a int16"):
        reg(type="int16", high=70000)
    r = reg(type="uint16")
    with pytest.raises(DriverError, match=r"'x' \(holding 0, uint16\): -1 does not fit"):
        r.encode(-1.0)


def test_overlapping_map_is_one_clear_error() -> None:
    with pytest.raises(ProfileError, match=r"'b' \(holding 1, uint16\) overlaps 'a' "
                                           r"\(holding 0, float32\)"):
        parse_map({"a": {"table": "holding", "address": 0, "type": "float32"},
                   "b": {"table": "holding", "address": 1, "type": "uint16"}}, "map")
    # the same address in another table is no overlap
    parse_map({"a": {"table": "holding", "address": 0, "type": "int16"},
               "b": {"table": "input", "address": 0, "type": "int16"}}, "map")


def test_entry_errors_name_the_key_path() -> None:
    with pytest.raises(ProfileError, match=r"map\.x\.adress: unknown key \(did you mean "
                                           r"'address'\?\)"):
        parse_entry("x", {"table": "holding", "adress": 3}, "map.x")
    with pytest.raises(ProfileError, match=r"map\.x\.address: expected an integer, got 'a'"):
        reg(address="a")
    with pytest.raises(ProfileError, match=r"map\.x\.table: 'holdin' is not one of .*did you "
                                           r"mean 'holding'"):
        parse_entry("x", {"table": "holdin", "address": 0}, "map.x")
    with pytest.raises(ProfileError, match=r"map\.x\.type: required"):
        parse_entry("x", {"table": "holding", "address": 0}, "map.x")
    with pytest.raises(ProfileError, match=r"map\.x\.type: a coil holds one bit"):
        parse_entry("x", {"table": "coil", "address": 0, "type": "int16"}, "map.x")
    with pytest.raises(ProfileError, match=r"map\.x\.access: a input table cannot be written"):
        parse_entry("x", {"table": "input", "address": 0, "type": "int16", "access": "rw"},
                    "map.x")


def test_reads_are_grouped_without_gaps() -> None:
    regs = parse_map({"a": {"table": "input", "address": 0, "type": "float32"},
                      "b": {"table": "input", "address": 2, "type": "uint16"},
                      "c": {"table": "input", "address": 5, "type": "uint16"},
                      "d": {"table": "holding", "address": 3, "type": "int16"}}, "m")
    blocks = plan_reads(regs.values())
    assert [(b.table, b.address, b.count) for b in blocks] == [
        ("holding", 3, 1), ("input", 0, 3), ("input", 5, 1)]


def test_writes_are_grouped_into_runs_in_the_order_given() -> None:
    regs = parse_map({"kp": {"table": "holding", "address": 0, "type": "float32"},
                      "ki": {"table": "holding", "address": 2, "type": "float32"},
                      "kd": {"table": "holding", "address": 6, "type": "float32"},
                      "mode": {"table": "holding", "address": 4, "type": "uint16"},
                      "run": {"table": "coil", "address": 3, "type": "bool"},
                      "on": {"table": "coil", "address": 4, "type": "bool"}}, "m")
    # mode (4) ends at 5 and kd starts at 6: a gap, so two runs
    blocks = plan_writes(regs[n] for n in ("on", "kd", "ki", "mode", "kp", "run"))
    assert [(b.table, b.address, b.count, [r.name for r in b.registers]) for b in blocks] == [
        ("coil", 3, 2, ["run", "on"]),
        ("holding", 6, 2, ["kd"]),
        ("holding", 0, 5, ["kp", "ki", "mode"]),
    ]


def test_long_write_runs_are_split_between_entries() -> None:
    # 70 adjacent float32 = 140 registers; function 16 carries at most 123
    regs = parse_map({f"g{i}": {"table": "holding", "address": 2 * i, "type": "float32"}
                      for i in range(70)}, "m")
    blocks = plan_writes(regs.values())
    assert [(b.address, b.count, len(b.registers)) for b in blocks] == [(0, 122, 61),
                                                                       (122, 18, 9)]
    coils = parse_map({f"c{i}": {"table": "coil", "address": i, "type": "bool"}
                       for i in range(2000)}, "m")
    assert [(b.address, b.count) for b in plan_writes(coils.values())] == [(0, 1968),
                                                                          (1968, 32)]


def test_an_input_table_is_never_planned_for_a_write() -> None:
    with pytest.raises(DriverError, match=r"'x' \(input 0, uint16\): a input table cannot "
                                          r"be written"):
        plan_writes([reg(table="input")])


def test_urls() -> None:
    assert str(parse_url("tcp://127.0.0.1:5020")) == "tcp://127.0.0.1:5020"
    assert parse_url("tcp://plc").port == 502
    rtu = parse_url("rtu:/dev/ttyUSB0?baudrate=9600&parity=e")
    assert (rtu.device, rtu.baudrate, rtu.parity) == ("/dev/ttyUSB0", 9600, "E")
    with pytest.raises(UsageError, match=r"unknown serial option 'baud'.*did you mean"):
        parse_url("rtu:/dev/ttyS0?baud=9600")
    with pytest.raises(UsageError, match="unknown scheme"):
        parse_url("udp://x:1")
    # urlsplit's own ValueError is a bad address like any other
    with pytest.raises(UsageError, match=r"^url: not an address: 'tcp://\[::1:502'"):
        parse_url("tcp://[::1:502")
