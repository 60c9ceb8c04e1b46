"""The fixed steps of a served plant on the (scaled) wall clock."""

from __future__ import annotations


class Stepper:
    """How many fixed steps of ``dt`` machine seconds are due at a wall time.

    Steps are counted from a fixed origin, so a late tick catches up instead of drifting;
    a stall longer than ``max_lag`` steps is dropped (the origin slips) rather than
    replayed in a burst, as a real machine would not replay lost time either.
    """

    def __init__(self, dt: float, scale: float, start: float, max_lag: int = 100) -> None:
        self.dt = dt
        self.scale = scale
        self.origin = start
        self.done = 0
        self.max_lag = max_lag
        self.dropped = 0

    def due(self, now: float) -> int:
        """Steps to take now (and counts them as taken)."""
        target = int((now - self.origin) * self.scale / self.dt + 1e-9)
        n = target - self.done
        if n > self.max_lag:
            self.dropped += n - self.max_lag
            self.origin += (n - self.max_lag) * self.dt / self.scale
            n = self.max_lag
        n = max(n, 0)
        self.done += n
        return n

    def next_time(self) -> float:
        """Wall time of the next step."""
        return self.origin + (self.done + 1) * self.dt / self.scale
