"""A recorded experiment and the checks that refuse data no model can be fitted to.

The record is what one trial recorded: sample times ``t`` (when each sample was taken,
about ``1 / sample_rate`` apart), the controller output ``u`` and the process value ``pv``.
An open-loop fit of pv on u needs only those, whether the loop was open (an output bump)
or closed (a set-point step with the drive's own PID running, u recorded): the
controller's part is in u.

Refused, each with one line naming what is wrong:

- too few samples, sample times out of order or with a gap of several periods;
- u that does not move (nothing excites the process);
- u or pv at a limit for more than one sample (the process was not driven as recorded:
  a saturated output, a transmitter at the end of its range);
- a response no larger than the noise (``noise larger than the step``), or none at all;
- a loop not at rest before the step (u or pv drifting: the previous step has not died
  away), which the fit, starting from rest, would take for the step's response.

A record too short for the dead time it shows is refused after the fit
(:mod:`carlatune.identify.fit`), when that dead time is known.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from carlatune.errors import UsageError

Array = NDArray[np.float64]

#: fewest samples a record may have
MIN_SAMPLES = 20
#: the longest gap between two samples, in sample periods
MAX_GAP = 5.0
#: samples a value may sit at a limit (one reading there is a peak touching it)
AT_LIMIT_SAMPLES = 2
#: a response must exceed this many standard deviations of the noise
RESPONSE_OVER_NOISE = 2.0
#: a change of pv below this many of its standard errors is no response at all
SIGNIFICANT = 4.0
#: before the step, u and pv may drift by at most this fraction of their change over the
#: record (and beyond their noise): the fit takes the loop to be at rest when it starts
AT_REST = 0.1


class BadData(UsageError):
    """An experiment's record that no model can be fitted to: exit 2, no model written."""


@dataclass(frozen=True)
class Record:
    t: Array
    u: Array
    pv: Array
    #: the size of the step that excited the loop (pv units; None: taken from pv)
    step: float | None = None
    #: the controller output's limits, the process value's range (None: not known)
    u_limits: tuple[float, float] | None = None
    pv_limits: tuple[float, float] | None = None
    #: the times the trial wrote to the drive (a set-point step): u may jump just after
    jumps: tuple[float, ...] = ()
    #: the profile key that sets how long the loop rests before the first jump
    rest_key: str = "trial.settle"

    @property
    def period(self) -> float:
        """The sample period (the median spacing: a trial stamps each sample with the time
        it was taken, a little off its grid)."""
        return float(np.median(np.diff(self.t)))

    @property
    def span(self) -> float:
        return float(self.t[-1] - self.t[0])

    def first_move(self) -> float:
        """The time u first leaves its initial level (beyond its own noise)."""
        u = self.u
        band = max(4.0 * noise_of(u), 1e-9 * max(1.0, float(np.max(np.abs(u)))))
        moved = np.nonzero(np.abs(u - u[0]) > band)[0]
        return float(self.t[moved[0]]) if moved.size else math.inf


def noise_of(y: Array) -> float:
    """The standard deviation of white noise on ``y``, from its second differences (which
    a smooth response barely moves): the median absolute one, scaled as for a normal
    distribution (``d2`` of white noise has variance ``6 sigma^2``)."""
    if len(y) < 3:
        return 0.0
    d2 = y[2:] - 2.0 * y[1:-1] + y[:-2]
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def _head(record: Record) -> int:
    """Samples at the start that show the level before the step."""
    before = int(np.searchsorted(record.t, record.first_move()))
    return max(3, min(before, len(record.t) // 4)) if before > 0 else 3


def excursion(record: Record) -> float:
    """How far pv moved from where it started (its first samples' median)."""
    pv = record.pv
    start = float(np.median(pv[:_head(record)]))
    return float(np.max(np.abs(pv - start)))


def response(record: Record) -> tuple[float, float]:
    """pv's change from its level before the step to its level over the record's last
    quarter (medians), and the standard error of that change under pv's noise."""
    pv, head = record.pv, _head(record)
    tail = max(3, len(pv) // 4)
    change = abs(float(np.median(pv[-tail:]) - np.median(pv[:head])))
    # a median's standard error is about 1.25 sigma / sqrt(n)
    error = 1.25 * noise_of(pv) * math.sqrt(1.0 / head + 1.0 / tail)
    return change, error


def step_size(record: Record) -> float:
    """The step the fit's error is a fraction of: the experiment's, else pv's excursion."""
    return abs(record.step) if record.step else excursion(record)


def _at_limit(name: str, y: Array, t: Array, limits: tuple[float, float] | None) -> None:
    if limits is None:
        return
    low, high = limits
    tol = 1e-6 * max(1.0, high - low)
    for value, side, mask in ((high, "high", y >= high - tol), (low, "low", y <= low + tol)):
        run = longest_run(mask)
        if run >= AT_LIMIT_SAMPLES:
            at = float(t[int(np.argmax(mask))])
            raise BadData(f"{name} sat at its {side} limit {value:g} for {run} samples (from "
                          f"t = {at:g} s): the process was not driven as recorded; "
                          "make the step smaller or move the operating point away from "
                          "the limit")


def longest_run(mask: NDArray[np.bool_]) -> int:
    best = n = 0
    for m in mask:
        n = n + 1 if m else 0
        best = max(best, n)
    return best


def _at_rest(record: Record) -> None:
    if not record.jumps:
        return
    before = record.t < record.jumps[0] - 1e-9 * record.period
    if before.sum() < 6:
        return
    for name, y in (("the controller output u", record.u), ("the process value pv", record.pv)):
        head = y[before]
        drift = abs(float(np.median(head[-3:]) - np.median(head[:3])))
        if drift > AT_REST * float(np.ptp(y)) and drift > RESPONSE_OVER_NOISE * 2 * noise_of(y):
            raise BadData(f"the loop was not at rest before the step: {name} moved by "
                          f"{drift:.3g} in the {record.jumps[0] - record.t[0]:g} s before it "
                          f"(a previous change still dying away); let it settle longer "
                          f"({record.rest_key}) and identify again")


def check(record: Record) -> None:
    """Refuse a record no model can be fitted to (:class:`BadData`)."""
    t, u, pv = record.t, record.u, record.pv
    n = len(t)
    if not (len(u) == n == len(pv)):
        raise BadData(f"the record's t, u and pv differ in length ({n}, {len(u)}, "
                      f"{len(pv)})")
    if n < MIN_SAMPLES:
        raise BadData(f"the record has {n} samples; a fit needs at least {MIN_SAMPLES} "
                      "(a longer recording or a higher sample rate)")
    if not all(np.all(np.isfinite(a)) for a in (t, u, pv)):
        raise BadData("the record holds non-finite values")
    dt = np.diff(t)
    if not dt.min() > 0:
        raise BadData("the record's sample times do not increase")
    if dt.max() > MAX_GAP * record.period:
        at = float(t[int(np.argmax(dt))])
        raise BadData(f"the record has a gap of {dt.max():.3g} s at t = {at:.3g} s (its "
                      f"samples are {record.period:.3g} s apart): the link fell behind")
    _at_rest(record)
    _at_limit("the controller output u", u, t, record.u_limits)
    _at_limit("the process value pv", pv, t, record.pv_limits)
    sigma = noise_of(pv)
    if record.step and abs(record.step) <= RESPONSE_OVER_NOISE * sigma:
        raise BadData(f"the noise on pv (standard deviation {sigma:.3g}) is larger than "
                      f"the step's response (a step of {abs(record.step):.3g}, less than "
                      f"{RESPONSE_OVER_NOISE:g} times the noise): make the step larger")
    change, error = response(record)
    if change <= SIGNIFICANT * error or excursion(record) == 0.0:
        raise BadData(f"no response: pv's level changed by {change:.3g} (noise "
                      f"{sigma:.3g}) while u moved by {float(np.ptp(u)):.3g}: check that pv "
                      "and u are this loop's")
    if change <= RESPONSE_OVER_NOISE * sigma:
        raise BadData(f"the noise on pv (standard deviation {sigma:.3g}) is larger than "
                      f"the step's response (a change of {change:.3g}, less than "
                      f"{RESPONSE_OVER_NOISE:g} times the noise): make the step larger")
    if not math.isfinite(record.first_move()):
        raise BadData(f"the controller output did not move (it stayed at {u[0]:g}): "
                      "nothing excited the process")
