"""The one outstanding candidate between ``ask`` and ``tell``, and the checks on ``tell``.

``ask`` is idempotent until the candidate is told: a loop that crashed after asking and
resumed from a checkpoint gets the same candidate again instead of a fresh draw.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from carlatune.errors import UsageError


def check_reward(owner: str, reward: Any) -> float:
    try:
        value = float(reward)
    except (TypeError, ValueError):
        raise UsageError(f"{owner}: reward must be a float, got {reward!r}") from None
    if not math.isfinite(value):
        raise UsageError(f"{owner}: reward must be finite, got {value!r} "
                         f"(tell a penalty for a failed trial, not NaN)")
    return value


def check_told(owner: str, pending: Mapping[str, float] | None,
               candidate: Mapping[str, Any]) -> None:
    """Refuse a tell for a candidate that was not the one asked, naming what differs."""
    if pending is None:
        raise UsageError(f"{owner}: tell without a pending ask (each tell answers one ask)")
    if not isinstance(candidate, Mapping):
        raise UsageError(f"{owner}: candidate must be a mapping name -> value, "
                         f"got {type(candidate).__name__}")
    for name in candidate:
        if name not in pending:
            raise UsageError(f"{owner}: candidate has unknown parameter {name!r}")
    for name, asked in pending.items():
        if name not in candidate:
            raise UsageError(f"{owner}: candidate lacks parameter {name!r}")
        try:
            value = float(candidate[name])
        except (TypeError, ValueError):
            raise UsageError(f"{owner}: parameter {name!r} must be a float, "
                             f"got {candidate[name]!r}") from None
        if not math.isclose(value, asked, rel_tol=1e-12, abs_tol=1e-12):
            raise UsageError(f"{owner}: parameter {name!r} = {value!r} was not asked "
                             f"(the pending candidate has {asked!r})")
