"""What a run puts back on every way out: every channel it writes, at the value that channel
held before the run's first write.

A run writes more than its tuned parameters: derived values, the channels its excitation
steps (a set-point), its abort writes, its start edge. Before the first write the tuner
reads each of them from the machine and journals what it read (a ``before`` line), so that
a resumed run puts back the machine's values, not the values of the trial it was killed
in. Where the medium cannot tell what a channel holds (a CAN command, a write-only
register) the value put back is the profile's: the baseline for a parameter or derived
value, ``safety.restore`` for any other channel, 0 for the start edge.

Whether every channel can be put back is checked before anything is opened
(:func:`carlatune.preflight.restorable`). The order of the put-back is the order of
:meth:`Profile.written_channels`: the parameters and
derived values first (ramped where ``max_step`` asks), so that the known-good controller is
in place before the set-point it is to hold comes back, then the excitation's and the abort
writes' channels (a drive's mode channel, which an output bump writes, first and alone:
back in automatic before its manual output returns), then the start edge, and last the
ownership token's channel
(``safety.owner``, :mod:`carlatune.owner`): the run's claim on the machine holds until
everything else is back.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from carlatune.drivers.base import Driver
from carlatune.errors import DriverError, UsageError
from carlatune.profile.model import Profile
from carlatune.trial import SetWriteError, ramp, written_values
from carlatune.yamlload import key_text

#: read-back tolerance: a float32 register holds about 7 significant digits
REL_TOL, ABS_TOL = 1e-6, 1e-9


def written_channels(profile: Profile) -> dict[str, str]:
    """Every channel a run may write, in put-back order, with the profile key that names it
    (for messages and the confirmation)."""
    return {c: key_text(path) or "" for c, path in profile.written_channels().items()}


def profile_values(profile: Profile) -> dict[str, float]:
    """What the profile says to put back where the machine cannot be read: parameters and
    derived values at the baseline, ``safety.restore`` for the rest, the start edge low.
    A channel with none of these is missing from the result."""
    base = written_values(profile, profile.baseline)
    out: dict[str, float] = {}
    for channel in written_channels(profile):
        if channel in base:
            out[channel] = base[channel]
        elif channel in profile.safety.restore:
            out[channel] = float(profile.safety.restore[channel])
        elif channel == profile.trial.start:
            out[channel] = 0.0
    return out


@dataclass(frozen=True)
class Before:
    """The values to put back, channel -> value in put-back order, and which of them were
    read from the machine (the rest are the profile's)."""

    values: dict[str, float]
    read: tuple[str, ...]

    def record(self) -> dict[str, Any]:
        # a list of pairs, not a mapping: the journal is written with sorted keys and the
        # order of the put-back is part of the record
        return {"values": [[c, v] for c, v in self.values.items()], "read": list(self.read)}

    @classmethod
    def from_record(cls, rec: Mapping[str, Any]) -> Before:
        return cls({str(c): float(v) for c, v in rec["values"]},
                   tuple(str(c) for c in rec["read"]))


def capture(driver: Driver, profile: Profile) -> Before:
    """Read what the machine holds on every channel the run writes (the driver is open and
    nothing has been written). A value the driver would refuse to write back (outside the
    channel's limits) is refused now, before the first write."""
    channels = written_channels(profile)
    readable = [c for c in channels if driver.reads_back(c)]
    held = dict(driver.read_back(readable) or {}) if readable else {}
    fallback = profile_values(profile)
    values: dict[str, float] = {}
    for channel, where in channels.items():
        value = held.get(channel, fallback.get(channel))
        if value is None:  # checked before opening (unrestorable); a driver that lied
            raise UsageError(f"{where}: channel {channel!r} could not be read back and the "
                             f"profile gives no safety.restore.{channel}")
        ch = driver.inputs[channel]
        if not (math.isfinite(value) and ch.contains(value)):
            raise UsageError(f"{where}: the machine holds {channel} = {value:g}, outside the "
                             f"channel's limits [{ch.low:g}, {ch.high:g}]: carlatune could not "
                             "put it back at the end, so it writes nothing; widen the "
                             "channel's limits or set the value on the machine first")
        values[channel] = value
    return Before(values, tuple(c for c in channels if c in held))


@dataclass(frozen=True)
class Outcome:
    ok: bool
    error: str | None
    #: channels read back and found right
    verified: tuple[str, ...]
    #: channels not read back: the medium cannot tell, or the attempt failed first
    unverified: tuple[str, ...]
    #: channels not known to be put back: not sent, or read back wrong, or sent and not
    #: read back because the attempt failed first (the ones to check on the machine)
    missing: tuple[str, ...]
    #: what the machine holds now for the ramped channels (the ramp's confirmed position;
    #: empty: not known)
    position: dict[str, float]


def put_back(driver: Driver, profile: Profile, before: Before,
             holding: Mapping[str, float] | None) -> Outcome:
    """Write ``before`` back (parameters ramped from where the machine is, then the rest)
    and read back every channel the medium can read. Where a ramp starts: read from the
    machine where the medium can (after a failed attempt, or a machine restarted on its
    own values, what the run last wrote is not what it holds), else ``holding``. A driver
    error ends the attempt and is in the outcome, with what was sent before it; anything
    else is raised."""
    ramped = set(written_values(profile, profile.baseline))
    start, owner = profile.trial.start, profile.safety.owner
    first = {c: v for c, v in before.values.items() if c in ramped}
    rest = {c: v for c, v in before.values.items()
            if c not in ramped and c not in (start, owner)}
    readable = [c for c in before.values if driver.reads_back(c)]
    sent: list[str] = []
    position: dict[str, float] = {}
    back: dict[str, float] = {}
    error = None
    try:
        if first:
            steps = profile.max_steps
            if any(c in steps for c in first) and all(driver.reads_back(c) for c in first):
                holding = driver.read_back(list(first))
            try:
                position = ramp(driver, profile, first, holding, undo=False)
            except SetWriteError as err:
                position = dict(err.position or {})
                raise
            sent += first
        mode = profile.mode_channel()
        if mode is not None and mode in rest:
            # alone, before the manual output it makes the drive ignore: written in one
            # request, a drive could apply the output first, still in manual
            driver.write({mode: rest.pop(mode)})
            sent.append(mode)
        if rest:
            driver.write(rest)
            sent += rest
        if start is not None and start in before.values and start not in ramped:
            driver.write({start: before.values[start]})  # see the module's docstring
            sent.append(start)
        if owner is not None and owner in before.values:
            driver.write({owner: before.values[owner]})  # last of all
            sent.append(owner)
        back = (driver.read_back(readable) if readable else None) or {}
    except DriverError as err:
        error = str(err)
        # what was sent before the error may well be on the machine: read it back, so that
        # the channels named as not put back are exactly those that are not
        back = _read_back_what_it_can(driver, [c for c in readable if c in sent])
    wrong = {c: v for c, v in back.items()
             if not math.isclose(v, before.values[c], rel_tol=REL_TOL, abs_tol=ABS_TOL)}
    if wrong and error is None:
        error = "read back " + ", ".join(f"{c} = {v:g} (wrote {before.values[c]:g})"
                                         for c, v in wrong.items())
    verified = tuple(c for c in before.values if c in back and c not in wrong)
    unverified = tuple(c for c in before.values if c not in back)
    missing = tuple(c for c in before.values
                    if c not in verified and not (c in sent and c not in readable))
    return Outcome(error is None, error, verified, unverified, missing, position)


def _read_back_what_it_can(driver: Driver, channels: list[str]) -> dict[str, float]:
    """After a failed write of the restore: what the channels sent before it hold (empty
    when there are none, or the machine does not answer this either)."""
    if not channels:
        return {}
    try:
        return dict(driver.read_back(channels) or {})
    except DriverError:
        return {}


def put_back_text(unverified: Sequence[str]) -> str:
    """How a successful put-back is told: read back, or sent where the medium cannot tell."""
    if unverified:
        return (f"yes, sent; not read back: {', '.join(unverified)} (the medium cannot "
                "tell)")
    return "yes, read back"
