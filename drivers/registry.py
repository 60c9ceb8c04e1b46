"""Driver registry: built-ins plus the ``carlatune.drivers`` entry-point group, imported lazily.

As python-can's interface registry: a profile names a driver (``sim``, ``modbus``, ``can``),
and the class is imported only when it is used, so ``carlatune --help`` never imports
pymodbus or python-can.
"""

from __future__ import annotations

import importlib

from carlatune.drivers.base import Driver

from carlatune.errors import UsageError
from carlatune.names import suggest

BUILTIN: dict[str, str] = {
    "sim": "carlatune.drivers.sim.driver:SimDriver",
    "modbus": "carlatune.drivers.modbus.driver:ModbusDriver",
    "can": "carlatune.drivers.can.driver:CanDriver",
}

ENTRY_POINT_GROUP = "carlatune.drivers"


def available() -> dict[str, str]:
    """Every known driver name and its import target (built-ins win over plugins)."""
    # importlib.metadata costs more to import than the rest of a refused command line
    from importlib.metadata import entry_points

    found = {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}
    found.update(BUILTIN)
    return found


def driver_class(name: str) -> type[Driver]:
    known = available()
    target = known.get(name)
    if target is None:
        raise UsageError(f"unknown driver {name!r}{suggest(name, known)}; "
                         f"known: {', '.join(sorted(known))}")
    module, _, attr = target.partition(":")
    cls = getattr(importlib.import_module(module), attr)
    if not (isinstance(cls, type) and issubclass(cls, Driver)):
        raise UsageError(f"driver {name!r}: {target} is not a Driver")
    return cls
