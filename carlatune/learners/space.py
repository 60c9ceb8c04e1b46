"""Parameter spaces: names with engineering bounds, mapped onto the unit cube internally.

Learners think in [0, 1] per parameter; users and the tuning loop speak engineering units
(a gain of 0.5..40, a set-point of 20..80 C). This module is the one place that converts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from carlatune.errors import UsageError


class Space:
    """Ordered parameters with their bounds; ``to_unit``/``from_unit`` convert one value."""

    def __init__(self, bounds: Mapping[str, Any]) -> None:
        if not isinstance(bounds, Mapping) or not bounds:
            raise UsageError("bounds: give at least one parameter as {name: (low, high)}")
        names: list[str] = []
        lows: list[float] = []
        highs: list[float] = []
        for name, pair in bounds.items():
            if not isinstance(name, str) or not name:
                raise UsageError(f"bounds: parameter names must be non-empty strings, "
                                 f"got {name!r}")
            try:
                low, high = (float(v) for v in pair)
            except (TypeError, ValueError):
                raise UsageError(f"bounds of {name!r}: expected (low, high), got {pair!r}") \
                    from None
            if not (math.isfinite(low) and math.isfinite(high)):
                raise UsageError(f"bounds of {name!r}: must be finite, got ({low}, {high})")
            if not low < high:
                raise UsageError(f"bounds of {name!r}: low must be below high, "
                                 f"got ({low}, {high})")
            names.append(name)
            lows.append(low)
            highs.append(high)
        self.names = names
        self.lows = lows
        self.highs = highs

    def __len__(self) -> int:
        return len(self.names)

    def from_unit(self, i: int, x: float) -> float:
        """Engineering value of parameter ``i`` at unit coordinate ``x`` (clamped in bounds)."""
        value = self.lows[i] + x * (self.highs[i] - self.lows[i])
        return min(self.highs[i], max(self.lows[i], value))

    def to_unit(self, i: int, value: float) -> float:
        return (value - self.lows[i]) / (self.highs[i] - self.lows[i])

    def index(self, name: str) -> int:
        """Position of parameter ``name``; UsageError naming it if unknown."""
        try:
            return self.names.index(name)
        except ValueError:
            from carlatune.names import suggest

            raise UsageError(f"unknown parameter {name!r}{suggest(name, self.names)}; "
                             f"known: {', '.join(self.names)}") from None

    def bounds(self) -> dict[str, tuple[float, float]]:
        return {n: (lo, hi) for n, lo, hi in zip(self.names, self.lows, self.highs, strict=True)}

    def span(self, i: int) -> float:
        return self.highs[i] - self.lows[i]
