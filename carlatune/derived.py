"""Derivations: values computed from the tuned parameters and written beside them.

The tractor of thesis 6.2.2 learns one slip factor and writes the three PID gains that eq
6.14 derives from it. A profile names a derivation (``derived: {gains: {using: ...}}``);
derivations are plain functions registered here by name, so no string of a profile is
ever evaluated.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

from carlatune.errors import UsageError
from carlatune.names import suggest

#: f(parameters, options) -> {output name: value}
Derivation = Callable[[Mapping[str, float], Mapping[str, float]], dict[str, float]]

# name -> "module:function", imported when used
DERIVATIONS: dict[str, str] = {}


def register_derivation(name: str, target: str) -> None:
    DERIVATIONS[name] = target


def derivation(name: str) -> Derivation:
    target = DERIVATIONS.get(name)
    if target is None:
        known = ", ".join(sorted(DERIVATIONS)) or "none"
        raise UsageError(f"unknown derivation {name!r}{suggest(name, DERIVATIONS)}; "
                         f"known: {known}")
    module, _, attr = target.partition(":")
    fn: Any = getattr(importlib.import_module(module), attr)
    return fn


# the tractor of thesis 6.2.2: one learned slip factor -> the PID gains of eq 6.14
register_derivation("tractor-slip-gains", "carlatune.drivers.sim.tractor:slip_gains")
