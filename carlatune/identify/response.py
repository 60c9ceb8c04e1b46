"""The response of a process model to a recorded controller output.

The recorded ``u`` is taken as varying linearly between its samples (a drive's PID moves
its output many times between two readings: a linear path is nearer to it than a held
value, which would shift the response by half a sample period and the dead time with it),
filtered on a grid ``FINE`` times finer than the record's, where a lag's discretization
for a linear input (first-order hold) is exact for the first lag and within a fraction of
a fine step for the second. The process value is that response ``L`` seconds late
(interpolated, so that the fit's error changes smoothly with ``L``) on the record's own
sample times.

Models, in deviation form (``v = u - u0``, ``pv = pv0 + y``):

- ``fopdt``: ``K e^{-Ls} / (T s + 1)``, parameters ``K, T, L``;
- ``sopdt``: ``K e^{-Ls} / ((T1 s + 1)(T2 s + 1))``, ``K, T1, T2, L``;
- ``integrating``: ``K e^{-Ls} / s``, ``K, L`` (``u0`` fitted too: the output that holds
  the level still).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.signal
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: fine steps per sample period
FINE = 10
#: each model's parameters (the process's; ``pv0`` and, integrating, ``u0`` come after)
PARAMETERS: dict[str, tuple[str, ...]] = {
    "fopdt": ("K", "T", "L"),
    "sopdt": ("K", "T1", "T2", "L"),
    "integrating": ("K", "L"),
}
KINDS = tuple(PARAMETERS)


def fine_grid(t: Array) -> Array:
    """A uniform grid over the record, ``FINE`` steps to its (median) sample period."""
    h = float(np.median(np.diff(t))) / FINE
    n = math.ceil((t[-1] - t[0]) / h - 1e-9)
    return t[0] + h * np.arange(n + 1)


def path(t: Array, u: Array, jumps: Sequence[float] = ()) -> tuple[Array, Array]:
    """The points of u's path: its samples, linear between them, except at the samples at
    ``jumps`` (the times the trial wrote to the drive: a set-point step, an output bump).
    There u is taken to jump at the write, as a drive's output kicks then rather than
    across a sample period: to the next sample's value just after it when the sample at
    the write still reads the old output (a PID that answers at its next cycle), from the
    previous sample's just before it when it reads the new one already (an output set by
    hand)."""
    if not len(jumps) or len(t) < 3:
        return t, u
    times, values = list(t), list(u)
    # the sample nearest each write; from the last, so that the earlier indices stay put
    for at in sorted({int(np.argmin(np.abs(t - j))) for j in jumps}, reverse=True):
        if not 0 < at < len(t) - 1:
            continue
        h = float(min(t[at] - t[at - 1], t[at + 1] - t[at]))
        if abs(u[at] - u[at - 1]) > abs(u[at + 1] - u[at]):
            times.insert(at, t[at] - h / (2 * FINE))
            values.insert(at, u[at - 1])
        else:
            times.insert(at + 1, t[at] + h / (2 * FINE))
            values.insert(at + 1, u[at + 1])
    return np.asarray(times), np.asarray(values)


def lag(v: Array, T: float, h: float) -> Array:
    """A unit-gain first-order lag of time constant ``T`` driven by ``v`` (linear between
    its samples, ``h`` apart), from rest at ``v[0]``: first-order-hold discretization."""
    if T <= 0:
        return v.copy()
    a = math.exp(-h / T)
    r = T / h * (1.0 - a)
    b1, b0 = 1.0 - r, r - a
    # the filter's state at rest on v[0] (direct form II transposed: b0 x + a y)
    y, _ = scipy.signal.lfilter([b1, b0], [1.0, -a], v, zi=[(b0 + a) * float(v[0])])
    return np.asarray(y, dtype=float)


def integral(v: Array, h: float) -> Array:
    """The running integral of ``v`` (trapezoidal: exact for a linear path), from 0."""
    out = np.empty_like(v)
    out[0] = 0.0
    np.cumsum((v[1:] + v[:-1]) * (h / 2.0), out=out[1:])
    return out


@dataclass(frozen=True)
class Input:
    """A recorded u prepared once for many responses: its path on the fine grid."""

    t: Array
    fine: Array
    u: Array

    @classmethod
    def of(cls, t: Array, u: Array, jumps: Sequence[float] = ()) -> Input:
        fine = fine_grid(t)
        return cls(t, fine, np.interp(fine, *path(t, u, jumps)))

    @property
    def h(self) -> float:
        return float(self.fine[1] - self.fine[0])


def undelayed(kind: str, lags: Sequence[float], x: Input, u0: float) -> Array:
    """The unit-gain response to ``u - u0`` with no dead time, on the fine grid."""
    v = x.u - u0
    if kind == "fopdt":
        return lag(v, lags[0], x.h)
    if kind == "sopdt":
        return lag(lag(v, lags[0], x.h), lags[1], x.h)
    if kind == "integrating":
        return integral(v, x.h)
    raise ValueError(f"unknown model {kind!r}")


def delay(y: Array, x: Input, L: float) -> Array:
    """A fine-grid response ``L`` seconds late, on the record's samples. The dead time
    delays the (smooth) response rather than the input: the same for a linear model, and
    smooth in ``L``, which the least squares' steps need."""
    return np.interp(x.t - L, x.fine, y, left=0.0)


def unit_response(kind: str, dynamics: Sequence[float], x: Input, u0: float) -> Array:
    """The response to ``u - u0`` of the model with unit gain and ``dynamics`` (its
    parameters after ``K``: ``T, L``; ``T1, T2, L``; ``L``), on the samples."""
    return delay(undelayed(kind, dynamics[:-1], x, u0), x, dynamics[-1])


def response(kind: str, parameters: Sequence[float], t: Array, u: Array, *, pv0: float,
             u0: float, jumps: Sequence[float] = ()) -> Array:
    """pv of the model ``kind`` with ``parameters`` (:data:`PARAMETERS` order) driven by
    the recorded ``u``."""
    return pv0 + parameters[0] * unit_response(kind, parameters[1:], Input.of(t, u, jumps),
                                               u0)
