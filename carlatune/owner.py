"""The ownership token: a run's mark on the machine, checked before every trial.

The machine's lock (:mod:`carlatune.machinelock`) keeps a second carlatune off a machine
from the same computer. Where the machine has a spare channel that can be written and read
back (a spare holding register), the profile names it (``safety.owner``) and the run
writes a random whole number there once it has read what the machine holds, then reads it
back before each trial: any other value means another program wrote the channel (a
second tuner on another computer, an HMI, a commissioning tool), and the run stops with a
safety stop, putting everything back as on every way out, the token's channel included
(it is one of :meth:`Profile.written_channels`, given up last).

Tokens are drawn from the operating system's random source, never from the run's seed: a
resumed or repeated run must not write the token a run before it left behind.
"""

from __future__ import annotations

import math
import secrets
from collections.abc import Iterable

from carlatune.drivers.base import Channel, Driver
from carlatune.errors import SafetyStop
from carlatune.restore import ABS_TOL, REL_TOL

#: tokens are whole numbers in this range, cut to the channel's limits: they fit any
#: integer register of 16 bits or more, signed or not, and a float32 holds them exactly;
#: 0 is left out, the value a register cleared by another program shows
TOKEN_LOW, TOKEN_HIGH = 1, 32767


def token_range(channel: Channel) -> tuple[int, int]:
    """The whole numbers a token on ``channel`` may take (empty when low > high)."""
    low = max(TOKEN_LOW, math.ceil(channel.low) if math.isfinite(channel.low) else TOKEN_LOW)
    high = min(TOKEN_HIGH,
               math.floor(channel.high) if math.isfinite(channel.high) else TOKEN_HIGH)
    return low, high


def new_token(channel: Channel, avoid: Iterable[float]) -> int:
    """A random token for ``channel``, none of the values in ``avoid`` (what the channel
    held before the run, what it holds now). Needs two whole numbers in the range
    (:func:`carlatune.preflight.owner_channel` checks it before anything is opened)."""
    low, high = token_range(channel)
    taken = {round(v) for v in avoid if math.isfinite(v) and float(v).is_integer()}
    free = (high - low + 1) - len({t for t in taken if low <= t <= high})
    if free < 1:
        raise SafetyStop(f"channel {channel.name!r} has no token value left to write")
    while True:
        token = low + secrets.randbelow(high - low + 1)
        if token not in taken:
            return token


class Owner:
    """The token on one channel of an open driver."""

    def __init__(self, driver: Driver, channel: str) -> None:
        self.driver = driver
        self.channel = channel
        self.token: int | None = None

    def _holds(self) -> float:
        back = self.driver.read_back([self.channel])
        if back is None:  # preflight refuses a channel the driver cannot read back
            raise SafetyStop(f"safety.owner: channel {self.channel!r} cannot be read back")
        return back[self.channel]

    def claim(self, before: float) -> int:
        """Write a fresh token (not ``before``, not what the channel holds) and read it
        back; a channel that does not keep it is no spare channel: a safety stop."""
        now = self._holds()
        token = new_token(self.driver.inputs[self.channel], (before, now))
        self.driver.write({self.channel: float(token)})
        self.token = token
        held = self._holds()
        if not _same(held, token):
            raise SafetyStop(f"safety.owner: channel {self.channel!r} does not keep what is "
                             f"written to it (wrote the run's token {token}, it reads "
                             f"{held:g}): another program writes it, or it is no spare "
                             "channel")
        return token

    def check(self) -> None:
        """Raise :class:`SafetyStop` unless the channel still holds this run's token. A
        failing read is a :class:`DriverError`, as any other on the link."""
        assert self.token is not None
        held = self._holds()
        if not _same(held, self.token):
            raise SafetyStop(f"another program wrote {self.channel}: it holds {held:g}, not "
                             f"this run's token {self.token} (safety.owner); stopped so "
                             "that two programs do not drive the machine at once")


def _same(value: float, token: int) -> bool:
    return math.isclose(value, token, rel_tol=REL_TOL, abs_tol=ABS_TOL)


__all__ = ["TOKEN_HIGH", "TOKEN_LOW", "Owner", "new_token", "token_range"]
