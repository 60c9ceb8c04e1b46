"""Wall-clock time, optionally scaled, for served simulations and the drivers that talk to them.

A plant served with ``--time-scale 5`` runs five machine seconds per wall second; a driver
configured with the same ``time_scale`` sees the same machine time, so a profile's settle
times and trial durations keep their meaning.
"""

from __future__ import annotations

import time
from collections.abc import Callable


class ScaledClock:
    """Machine time = ``scale`` x monotonic wall time."""

    def __init__(self, scale: float = 1.0, *,
                 monotonic: Callable[[], float] = time.monotonic,
                 sleeper: Callable[[float], None] = time.sleep) -> None:
        if not scale > 0:
            raise ValueError(f"time scale must be > 0, got {scale}")
        self.scale = scale
        self._monotonic = monotonic
        self._sleep = sleeper

    def now(self) -> float:
        return self._monotonic() * self.scale

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self._sleep(seconds / self.scale)


def machine_seconds(clock: object, seconds: float) -> str:
    """``seconds`` measured on a driver's ``clock``, for a message: plain on a wall clock (a
    real machine) or a simulated plant's virtual clock, and with the wall time beside it on
    a scaled clock, whose seconds are not the ones the user waited."""
    scale = clock.scale if isinstance(clock, ScaledClock) else 1.0
    if scale == 1.0:
        return f"{seconds:.3g} s"
    return (f"{seconds:.3g} s of machine time (time scale {scale:g}: {seconds / scale:.3g} s "
            f"of wall time)")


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
