"""Register-map files (``profiles/maps/<machine>.modbus.yaml``).

A map file describes a device: where it listens (``url``, ``device_id``) and its channels.
A profile's ``driver.modbus`` section points at one with ``map:``, and ``carlatune serve``
reads the same file, so a served machine and its profile agree on the address by
construction. Keys given in the profile section override the file's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from carlatune.drivers.modbus.registers import Register, parse_map
from carlatune.drivers.section import Section

from carlatune.errors import ProfileError

MAP_KEYS = ("url", "device_id", "channels", "machine")


@dataclass(frozen=True)
class ModbusMap:
    registers: dict[str, Register]
    url: str | None = None
    device_id: int | None = None
    machine: str | None = None


def read_yaml(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ProfileError(f"cannot read: {err.strerror}", path=str(path)) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise ProfileError(f"not valid YAML: {getattr(err, 'problem', err)}",
                           path=str(path), line=line) from None


def parse_modbus_map(data: Any, source: str) -> ModbusMap:
    s = Section(data, source, MAP_KEYS)
    return ModbusMap(registers=parse_map(s.raw("channels"), s.key("channels")),
                     url=s.string("url") if s.has("url") else None,
                     device_id=s.integer("device_id", low=0, high=255)
                     if s.has("device_id") else None,
                     machine=s.string("machine") if s.has("machine") else None)


def load_modbus_map(path: Path) -> ModbusMap:
    return parse_modbus_map(read_yaml(path), str(path))
