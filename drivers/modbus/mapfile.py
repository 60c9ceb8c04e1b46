"""Register-map files (``profiles/maps/<machine>.modbus.yaml``).

A map file describes a device: where it listens (``url``, ``device_id``) and its channels.
A profile's ``driver.modbus`` section points at one with ``map:``, and ``carlatune serve``
reads the same file, so a served machine and its profile agree on the address by
construction. Keys given in the profile section override the file's. The file is read
through :mod:`carlatune.yamlload` (its limits), and every error in it names the file, the
line and the key (``tank.modbus.yaml:14: channels.kp.address: ...``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from carlatune.drivers.modbus.registers import Register, parse_map
from carlatune.drivers.modbus.url import parse_url
from carlatune.drivers.section import Place, Section

from carlatune.errors import UsageError
from carlatune.yamlload import read_yaml

MAP_KEYS = ("url", "device_id", "channels", "machine")


@dataclass(frozen=True)
class ModbusMap:
    registers: dict[str, Register]
    url: str | None = None
    device_id: int | None = None
    machine: str | None = None


def parse_modbus_map(data: Any, where: str | Place) -> ModbusMap:
    """A map from its loaded data; ``where`` names it in errors (a :class:`Place` at the top
    of the file it was read from, for errors with lines)."""
    s = Section(data, where, MAP_KEYS)
    url = s.string("url") if s.has("url") else None
    if url is not None:
        try:
            parse_url(url, s.place("url").key)
        except UsageError as err:
            raise s.place("url").error(str(err), keyed=False) from None
    return ModbusMap(registers=parse_map(s.raw("channels"), s.place("channels")),
                     url=url,
                     device_id=s.integer("device_id", low=0, high=255)
                     if s.has("device_id") else None,
                     machine=s.string("machine") if s.has("machine") else None)


def load_modbus_map(path: Path) -> ModbusMap:
    doc = read_yaml(path, "register map")
    return parse_modbus_map(doc.data, Place.top(doc))
