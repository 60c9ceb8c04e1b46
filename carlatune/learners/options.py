"""Learner options: declared once per learner with defaults and checks, validated by name.

An unknown option is a :class:`~carlatune.errors.UsageError` with a "did you mean"; a bad
value names the option and what it accepts. Profiles, ``make_learner`` and direct
construction all go through :func:`resolve`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from carlatune.errors import UsageError
from carlatune.names import suggest


@dataclass(frozen=True)
class Option:
    default: Any
    check: Callable[[Any], bool]
    accepts: str
    help: str = ""


def positive(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def non_negative(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v >= 0


def unit_open(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and 0 < v < 1


def count(minimum: int) -> Callable[[Any], bool]:
    return lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= minimum


def optional(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda v: v is None or check(v)


def boolean(v: Any) -> bool:
    return isinstance(v, bool)


def one_of(*choices: Any) -> Callable[[Any], bool]:
    return lambda v: v in choices


def resolve(owner: str, spec: Mapping[str, Option], given: Mapping[str, Any]) -> dict[str, Any]:
    """The full option set: defaults overridden by ``given``, every value checked."""
    out = {name: opt.default for name, opt in spec.items()}
    for name, value in given.items():
        if name not in spec:
            raise UsageError(f"{owner}: unknown option {name!r}{suggest(name, spec)}; "
                             f"known: {', '.join(sorted(spec))}")
        opt = spec[name]
        if isinstance(value, int) and not isinstance(value, bool) and isinstance(opt.default,
                                                                                 float):
            value = float(value)
        if not opt.check(value):
            raise UsageError(f"{owner}: option {name!r} must be {opt.accepts}, got {value!r}")
        out[name] = value
    return out
