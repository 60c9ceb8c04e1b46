"""The inputs a plant steps on, as a machine scanning its inputs sees them: one rule for
every host of a plant (:class:`~carlatune.drivers.sim.driver.SimDriver`, the served
Modbus device, the served CAN node).

A plant sees its inputs only when it steps, as a PLC sees them only when it scans. A value
replaced before any step (a start pulse shorter than the step, or than the stepping's
latency on a busy computer) would vanish unseen; a real machine would be driven with a
longer pulse, so the host steps the plant once on the inputs as they were first, and the
pulse is seen. Writing a value the plant already holds owes no step (a periodic command
frame repeats its values).

Every value is clamped into its input's limits, and a value that is not finite or names no
input is dropped (the input keeps its last good value): a host's own checks refuse such
writes first (the driver base, a Modbus exception); this is the last guard before the plant.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from carlatune.drivers.base import Channel


class InputLatch:
    """The latched inputs (:attr:`values`) and the ones written since the plant last
    stepped on them."""

    def __init__(self, inputs: Mapping[str, Channel], initial: Mapping[str, float]) -> None:
        self.inputs = inputs
        #: what the plant steps on next
        self.values: dict[str, float] = dict(initial)
        self._unseen: set[str] = set()

    def admit(self, values: Mapping[str, float]) -> dict[str, float]:
        """``values`` as the plant may see them: inputs only, finite, within limits."""
        admitted = {}
        for name, value in values.items():
            channel = self.inputs.get(name)
            if channel is not None and math.isfinite(value):
                admitted[name] = min(max(float(value), channel.low), channel.high)
        return admitted

    def write(self, values: Mapping[str, float]) -> dict[str, float] | None:
        """Latch ``values``. Returns the inputs as they were when a value the plant has not
        stepped on is replaced by another: the host must step the plant once on them (now,
        or before its next step); None when no step is owed."""
        admitted = self.admit(values)
        owed = any(name in self._unseen and value != self.values[name]
                   for name, value in admitted.items())
        before = dict(self.values) if owed else None
        if owed:  # the step owed sees everything written so far
            self._unseen.clear()
        self.values.update(admitted)
        self._unseen.update(admitted)
        return before

    def stepped(self) -> None:
        """The plant stepped on :attr:`values`: nothing written is unseen any more."""
        self._unseen.clear()
