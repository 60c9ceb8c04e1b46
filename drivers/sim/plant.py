"""The plant interface (gymnasium-like, with no gym dependency) and the plant registry.

A plant integrates in fixed steps of ``dt`` seconds of simulated time. Its inputs are
latched: ``step(inputs)`` applies the latest value of every input (as a register holds the
last value written) and returns every output. ``reset(seed=...)`` starts it anew; the same
seed gives the same trajectory for the same inputs (noise, drift and friction included).
"""

from __future__ import annotations

import difflib
import importlib
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

from carlatune.drivers.base import Channel

from carlatune.errors import UsageError


class Plant(ABC):
    """Base class of a simulated machine."""

    #: registry name, as a profile names it (``driver: {sim: {plant: linear-motor}}``)
    name: ClassVar[str] = ""
    #: integration step, seconds of simulated time
    dt: float = 0.01
    #: the longest one trial can last from its start edge, seconds (a profile's ``duration``
    #: must cover it; the contract checker waits this long for ``done``)
    trial_time: float = math.inf
    inputs: dict[str, Channel]
    outputs: dict[str, Channel]

    def __init__(self) -> None:
        self.inputs: dict[str, Channel] = {}
        self.outputs: dict[str, Channel] = {}

    @abstractmethod
    def reset(self, *, seed: int | None = None) -> dict[str, float]:
        """Start anew from a seeded initial state; return every output."""

    @abstractmethod
    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        """Advance ``dt`` seconds with ``inputs`` (every input's latched value); return every
        output."""

    def defaults(self) -> dict[str, float]:
        """Each input's value before anything is written (the machine's own setting)."""
        return {name: max(min(0.0, ch.high), ch.low) for name, ch in self.inputs.items()}


# name -> "module:Class", imported only when asked for
PLANTS: dict[str, str] = {
    "linear-motor": "carlatune.drivers.sim.linear_motor:LinearMotor",
    "tractor": "carlatune.drivers.sim.tractor:Tractor",
    "wire-winder": "carlatune.drivers.sim.wire_winder:WireWinder",
    "reservoirs": "carlatune.drivers.sim.reservoirs:Reservoirs",
    "double-integrator": "carlatune.drivers.sim.double_integrator:DoubleIntegrator",
    "dc-motor": "carlatune.drivers.sim.dc_motor:DCMotor",
    "fopdt-pid": "carlatune.drivers.sim.fopdt_pid:FopdtPid",
    "process": "carlatune.drivers.sim.process:Process",
}


def register_plant(name: str, target: str) -> None:
    """Register a plant class by import path (``"carlatune.drivers.sim.motor:LinearMotor"``)."""
    PLANTS[name] = target


def plant_class(name: str) -> type[Plant]:
    target = PLANTS.get(name)
    if target is None:
        close = difflib.get_close_matches(name, list(PLANTS), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UsageError(f"unknown plant {name!r}{hint}; known: {', '.join(sorted(PLANTS))}")
    module, _, attr = target.partition(":")
    cls = getattr(importlib.import_module(module), attr)
    if not (isinstance(cls, type) and issubclass(cls, Plant)):
        raise UsageError(f"plant {name!r}: {target} is not a Plant")
    return cls


def make_plant(name: str, **options: Any) -> Plant:
    """Build a registered plant; unknown options are a clear error naming the plant."""
    cls = plant_class(name)
    try:
        return cls(**options)
    except TypeError as err:
        raise UsageError(f"plant {name!r}: {err}") from err


def builtin_plants() -> list[str]:
    """Names of the plants carlatune ships (not those registered by tests or plugins)."""
    return sorted(n for n, target in PLANTS.items() if target.startswith("carlatune."))
