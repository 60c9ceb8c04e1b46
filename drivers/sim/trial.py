"""What every plant's trial shares: the ``start``/``done`` channels and the start-edge latch.

A trial begins on a rising edge of ``start`` (the value crossing 0.5 upwards), as a PLC
reacts to a push button, so holding ``start`` high never begins a second trial.
"""

from __future__ import annotations

import math
import random

from carlatune.drivers.base import Channel

from carlatune.errors import UsageError

START = Channel("start", "", 0.0, 1.0, "a rising edge begins a trial")
DONE = Channel("done", "", 0.0, 1.0, "1 once the current trial is over (0 before the first)")


def channels(*chans: Channel) -> dict[str, Channel]:
    """Channels keyed by name, in the order given."""
    return {ch.name: ch for ch in chans}


class StartEdge:
    """Detects the rising edge of the latched ``start`` input."""

    __slots__ = ("_high",)

    def __init__(self) -> None:
        self._high = False

    def reset(self) -> None:
        self._high = False

    def __call__(self, value: float) -> bool:
        high = value >= 0.5
        rose = high and not self._high
        self._high = high
        return rose


def make_rng(seed: int | None) -> random.Random:
    """The plant's random source: stdlib ``random`` because per-step scalar draws from it are
    several times cheaper than numpy's, and a plant step draws one or two numbers."""
    return random.Random(seed)


def require(condition: bool, plant: str, message: str) -> None:
    """Option validation: one clear error naming the plant and the option."""
    if not condition:
        raise UsageError(f"plant {plant!r}: {message}")


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)
