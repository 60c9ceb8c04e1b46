"""Derivations: values computed from the tuned parameters and written beside them.

The tractor of thesis 6.2.2 learns one slip factor and writes the three PID gains that eq
6.14 derives from it. A profile names a derivation (``derived: {gains: {using: ...}}``);
derivations are plain functions registered here by name, so no string of a profile is
ever evaluated.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping
from typing import Any

from carlatune.errors import UsageError
from carlatune.names import suggest

#: f(parameters, options) -> {output name: value}
Derivation = Callable[[Mapping[str, float], Mapping[str, float]], dict[str, float]]

# name -> the function, or "module:function" (a plugin's), imported when used
DERIVATIONS: dict[str, Derivation | str] = {}


def register_derivation(name: str, target: Derivation | str) -> None:
    DERIVATIONS[name] = target


def derivation(name: str) -> Derivation:
    target = DERIVATIONS.get(name)
    if target is None:
        known = ", ".join(sorted(DERIVATIONS)) or "none"
        raise UsageError(f"unknown derivation {name!r}{suggest(name, DERIVATIONS)}; "
                         f"known: {known}")
    if not isinstance(target, str):
        return target
    module, _, attr = target.partition(":")
    fn: Any = getattr(importlib.import_module(module), attr)
    return fn


# -- the tractor of thesis 6.2.2: one learned slip factor -> the PID gains of eq 6.14 --------
#: defaults shared by the plant and the gain formula
SPEED = 2.0
WHEELBASE = 2.5
KD_EQ = 5.0


def tractor_gains_from_slip(slip: float, *, kd_eq: float = KD_EQ, speed: float = SPEED,
                            wheelbase: float = WHEELBASE) -> dict[str, float]:
    """PID gains of thesis eq 6.14 from a slip factor ``kT`` and the aggressiveness ``Kd_eq``.

    ``Kd = Kd_eq / v^2``, ``Kp = kT v^2 Kd^2 / (3 LT)``, ``Ki = kT^2 v^4 Kd^3 / (27 LT^2)``:
    with the true slip these put the three poles of the linearized error loop together at
    ``-kT Kd_eq / (3 LT)``. The profile writes them with ``slip`` itself (the feed-forward
    of eq 6.13 uses it too).
    """
    for key, value in (("slip", slip), ("kd_eq", kd_eq), ("speed", speed),
                       ("wheelbase", wheelbase)):
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"tractor gains: {key} must be a positive number, got {value!r}")
    kd = kd_eq / speed**2
    kp = slip * speed**2 * kd**2 / (3.0 * wheelbase)
    ki = slip**2 * speed**4 * kd**3 / (27.0 * wheelbase**2)
    return {"kp": kp, "kd": kd, "ki": ki}


def slip_gains(parameters: Mapping[str, float], options: Mapping[str, float]) -> dict[str, float]:
    """The derivation ``tractor-slip-gains``: the
    eq 6.14 gains from the profile's ``slip`` parameter; options ``kd_eq``, ``speed`` and
    ``wheelbase`` (the machine's constants; the defaults are the simulated tractor's)."""
    unknown = sorted(set(options) - {"kd_eq", "speed", "wheelbase"})
    if unknown:
        raise UsageError(f"tractor-slip-gains: unknown option {unknown[0]!r}; known: "
                         "kd_eq, speed, wheelbase")
    if "slip" not in parameters:
        raise UsageError("tractor-slip-gains: the profile has no parameter 'slip'")
    return tractor_gains_from_slip(float(parameters["slip"]),
                                   kd_eq=float(options.get("kd_eq", KD_EQ)),
                                   speed=float(options.get("speed", SPEED)),
                                   wheelbase=float(options.get("wheelbase", WHEELBASE)))


register_derivation("tractor-slip-gains", slip_gains)
