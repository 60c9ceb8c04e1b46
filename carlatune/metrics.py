"""Metrics over a recorded signal: the building blocks of a profile's reward.

Each metric takes the sample times (seconds since the trial's start), the signal and,
for error metrics, the reference (a constant set-point or another recorded signal), and
returns one float. Integrals use the trapezoidal rule over the actual sample times, so a
trial that ends early is scored on what was recorded. ``first_time`` returns ``inf`` when
the event never happens; the ``gaussian`` transform maps that to a reward of 0 (the linear
motor's time task, thesis 6.2.1).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Sample:
    t: Array
    y: Array
    ref: Array | None
    threshold: float | None
    band: float


def _trapz(t: Array, v: Array) -> float:
    if len(t) < 2:
        return 0.0
    return float(np.trapezoid(v, t))


def _error(s: Sample) -> Array:
    return (s.ref - s.y) if s.ref is not None else -s.y


def _step(s: Sample) -> tuple[float, float]:
    """(initial value, final reference) of a step response."""
    r = float(s.ref[-1]) if s.ref is not None else 0.0
    return float(s.y[0]), r


def iae(s: Sample) -> float:
    return _trapz(s.t, np.abs(_error(s)))


def ise(s: Sample) -> float:
    return _trapz(s.t, _error(s) ** 2)


def itae(s: Sample) -> float:
    return _trapz(s.t, s.t * np.abs(_error(s)))


def overshoot(s: Sample) -> float:
    y0, r = _step(s)
    size = r - y0
    if size == 0:
        return float(np.max(np.abs(s.y - r)))
    return max(0.0, float(np.max((s.y - r) * np.sign(size))) / abs(size))


def settling_time(s: Sample) -> float:
    y0, r = _step(s)
    tol = s.band * max(abs(r - y0), 1e-12)
    outside = np.nonzero(np.abs(s.y - r) > tol)[0]
    if len(outside) == 0:
        return float(s.t[0])
    last = outside[-1]
    return float(s.t[last + 1]) if last + 1 < len(s.t) else math.inf


def rise_time(s: Sample) -> float:
    y0, r = _step(s)
    size = r - y0
    if size == 0:
        return 0.0
    frac = (s.y - y0) / size
    lo = np.nonzero(frac >= 0.1)[0]
    hi = np.nonzero(frac >= 0.9)[0]
    if len(lo) == 0 or len(hi) == 0:
        return math.inf
    return float(s.t[hi[0]] - s.t[lo[0]])


def steady_state_error(s: Sample) -> float:
    tail = max(1, len(s.y) // 10)
    e = _error(s)
    return float(abs(np.mean(e[-tail:])))


def effort(s: Sample) -> float:
    return _trapz(s.t, s.y ** 2)


def final(s: Sample) -> float:
    return float(s.y[-1])


def mean(s: Sample) -> float:
    return float(np.mean(s.y))


def maximum(s: Sample) -> float:
    return float(np.max(s.y))


def minimum(s: Sample) -> float:
    return float(np.min(s.y))


def _need_threshold(s: Sample) -> float:
    if s.threshold is None:
        raise ValueError("needs a threshold")
    return s.threshold


def first_time(s: Sample) -> float:
    hit = np.nonzero(s.y >= _need_threshold(s))[0]
    return float(s.t[hit[0]]) if len(hit) else math.inf


def _fraction(t: Array, mask: NDArray[np.bool_]) -> float:
    if len(t) < 2:
        return float(mask.mean()) if len(mask) else 0.0
    dt = np.diff(t)
    return float(np.sum(dt * mask[:-1]) / np.sum(dt))


def time_above(s: Sample) -> float:
    return _fraction(s.t, s.y >= _need_threshold(s))


def time_below(s: Sample) -> float:
    return _fraction(s.t, s.y <= _need_threshold(s))


@dataclass(frozen=True)
class Metric:
    function: Callable[[Sample], float]
    doc: str
    needs_reference: bool = False
    needs_threshold: bool = False


METRICS: dict[str, Metric] = {
    "iae": Metric(iae, "integral of the absolute error |r - y| dt", needs_reference=True),
    "ise": Metric(ise, "integral of the squared error (r - y)^2 dt", needs_reference=True),
    "itae": Metric(itae, "integral of time-weighted absolute error t |r - y| dt",
                   needs_reference=True),
    "overshoot": Metric(overshoot, "largest excursion past the reference, as a fraction of "
                        "the step size", needs_reference=True),
    "settling_time": Metric(settling_time, "time after which |y - r| stays inside `band` "
                            "times the step size (inf if it never settles)",
                            needs_reference=True),
    "rise_time": Metric(rise_time, "time from 10 % to 90 % of the step (inf if never)",
                        needs_reference=True),
    "steady_state_error": Metric(steady_state_error, "|r - y| averaged over the last tenth "
                                 "of the recording", needs_reference=True),
    "effort": Metric(effort, "integral of the signal squared (a control signal's effort)"),
    "final": Metric(final, "the last recorded value (e.g. an accumulated cost)"),
    "mean": Metric(mean, "the mean recorded value"),
    "max": Metric(maximum, "the largest recorded value"),
    "min": Metric(minimum, "the smallest recorded value"),
    "first_time": Metric(first_time, "time of the first sample at or above `threshold` "
                         "(inf if never)", needs_threshold=True),
    "time_above": Metric(time_above, "fraction of the recording at or above `threshold`",
                         needs_threshold=True),
    "time_below": Metric(time_below, "fraction of the recording at or below `threshold`",
                         needs_threshold=True),
}


def gaussian(value: float, target: float, c: float) -> float:
    """exp(-c (value - target)^2), 0 for an infinite value."""
    if not math.isfinite(value):
        return 0.0
    return math.exp(-c * (value - target) ** 2)


def markdown_table() -> str:
    rows = ["| metric | what it measures | needs |", "|---|---|---|"]
    for name, m in METRICS.items():
        needs = ("`setpoint` or `reference`" if m.needs_reference
                 else "`threshold`" if m.needs_threshold else "")
        rows.append(f"| `{name}` | {m.doc} | {needs} |")
    return "\n".join(rows) + "\n"
