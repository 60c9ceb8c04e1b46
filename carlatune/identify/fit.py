"""Least-squares fits of the process models to a record, and the choice between them.

Each model's response to the recorded u (:mod:`carlatune.identify.response`) is fitted to
the recorded pv with ``scipy.optimize.least_squares``. The gain and the offsets enter the
response linearly, so for given dynamics (time constants, dead time) they have a closed
form: the starting points are the step response's own estimate (the delay until pv leaves
its noise band, the time to 63 % of its change) and the best of a coarse grid of dynamics
around it, each with its linear part solved; the search then refines every parameter at
once from the best of them.

What a fit reports: the parameters, their standard errors (from the Jacobian at the
optimum, ``s^2 (J^T J)^-1`` with ``s^2`` the residuals' variance; residuals that are not
white make them optimistic), the RMS error and that error as a fraction of the step.

The choice between the models: the least Bayesian information criterion,
``n ln(RSS / n) + p ln(n)`` (``p`` the fitted parameters, offsets included), so that a
model with more parameters is chosen only when it fits better than its extra parameters
alone would make it (a second lag of nothing, fitted to the noise, is not). A SOPDT fit
whose second lag is shorter than half a sample period is not a candidate: the samples
cannot tell that lag from dead time, and the FOPDT fit is the same model.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from carlatune.identify.record import (
    Array,
    BadData,
    Record,
    check,
    excursion,
    noise_of,
    step_size,
)
from carlatune.identify.response import (
    KINDS,
    PARAMETERS,
    Input,
    delay,
    undelayed,
    unit_response,
)

#: a record must be at least this many dead times long after u first moves
DEAD_TIMES_IN_RECORD = 4.0
#: a fit whose RMS error exceeds this fraction of the step is no model of the loop
MAX_ERROR_FRACTION = 0.25
#: a parameter whose standard error exceeds this fraction of its value is not determined
MAX_RELATIVE_ERROR = 0.5


@dataclass(frozen=True)
class Fit:
    kind: str
    #: the process's parameters (PARAMETERS order), then pv0 (and u0 for integrating)
    parameters: dict[str, float]
    #: their standard errors, in the same units (inf: not determined)
    errors: dict[str, float]
    rms: float
    #: rms as a fraction of the step
    fraction: float
    bic: float
    #: the noise on pv (standard deviation, estimated from the record)
    noise: float
    samples: int
    #: the output the response is a deviation from (its level before the step; fitted for
    #: an integrating model: the output that holds the level still)
    u0: float
    #: the model's pv on the record's samples
    fitted: Array = field(repr=False, compare=False)

    @property
    def process(self) -> dict[str, float]:
        """The process's parameters alone (no offsets)."""
        return {k: self.parameters[k] for k in PARAMETERS[self.kind]}

    def relative_errors(self) -> dict[str, float]:
        return {k: (self.errors[k] / abs(v) if v else math.inf)
                for k, v in self.process.items() if not (k == "L" and v == 0)}


def _linear(kind: str, y: Array, record: Record) -> tuple[Array, float]:
    """The gain and offsets that fit best for a unit response ``y``: ``(coefficients,
    rss)``. Self-regulating: ``pv = pv0 + K y``; integrating: ``pv = pv0 + K y - c t``
    (``c = K (u0' - u0)``, the output that holds the level differing from ``u0``)."""
    columns = [np.ones_like(y), y]
    if kind == "integrating":
        columns.append(-(record.t - record.t[0]))
    design = np.column_stack(columns)
    coef, *_ = np.linalg.lstsq(design, record.pv, rcond=None)
    resid = record.pv - design @ coef
    return np.asarray(coef, dtype=float), float(resid @ resid)


def step_guess(record: Record) -> dict[str, float]:
    """The step response's estimate: ``L`` until pv leaves its noise band after u first
    moves, ``T`` until 63 % of its largest change after that, ``K`` that change over u's."""
    t, u, pv = record.t, record.u, record.pv
    t_move = record.first_move()
    before = t < t_move
    pv0 = float(np.median(pv[before])) if before.any() else float(pv[0])
    u0 = float(np.median(u[before])) if before.any() else float(u[0])
    after = ~before
    band = max(4.0 * noise_of(pv), 1e-3 * max(excursion(record), 1e-12))
    left = after & (np.abs(pv - pv0) > band)
    t_left = float(t[np.argmax(left)]) if left.any() else t_move
    L = max(0.0, t_left - t_move)
    dpv = pv - pv0
    peak = int(np.argmax(np.abs(dpv)))
    reached = after & (np.abs(dpv) >= 0.63 * abs(dpv[peak]))
    t63 = float(t[np.argmax(reached)]) if reached.any() else float(t[-1])
    T = max(t63 - t_left, record.period)
    du = float(u[peak] - u0) or float(np.ptp(u)) or 1.0
    return {"K": abs(dpv[peak] / du) or 1.0, "T": T, "L": L}


def _starts(kind: str, guess: dict[str, float], record: Record
            ) -> Iterable[tuple[list[float], list[float]]]:
    """Dynamics to start from, as (lags, delays to try with them): the step response's,
    then a grid around it."""
    h, span = record.period, record.span
    T, L = guess["T"], guess["L"]
    lags = np.geomspace(h / 2, max(2 * span, 4 * T), 14)
    delays = [float(d) for d in np.unique(np.concatenate([[L], np.linspace(0.0, span / 3,
                                                                           13)]))]
    if kind == "fopdt":
        yield [T], [L]
        for tt in lags:
            yield [float(tt)], delays
    elif kind == "sopdt":
        yield [0.8 * T, 0.2 * T], [L]
        for tt in lags:
            for share in (0.05, 0.2, 0.5):
                yield [float(tt), share * float(tt)], delays
    else:
        yield [], delays


def _best_start(kind: str, record: Record, x: Input, u0: float) -> tuple[list[float], Array]:
    """The starting dynamics of least error, with their gain and offsets."""
    best: tuple[float, list[float], Array] | None = None
    for lags, delays in _starts(kind, step_guess(record), record):
        y = undelayed(kind, lags, x, u0)
        for L in delays:
            coef, rss = _linear(kind, delay(y, x, L), record)
            if best is None or rss < best[0]:
                best = (rss, [*lags, L], coef)
    assert best is not None
    return best[1], best[2]


def fit_model(kind: str, record: Record) -> Fit:
    """The least-squares fit of ``kind`` to ``record`` (checked first)."""
    check(record)
    if kind not in KINDS:
        raise ValueError(f"unknown model {kind!r}")
    h, span = record.period, record.span
    t_move = record.first_move()
    u0 = float(np.median(record.u[record.t < t_move])) if t_move > record.t[0] \
        else float(record.u[0])
    x = Input.of(record.t, record.u, record.jumps)
    best, coef = _best_start(kind, record, x, u0)
    names = [*PARAMETERS[kind], "pv0", *(["u0"] if kind == "integrating" else [])]
    # x: K, dynamics..., pv0 (, u0); the gain's sign kept as found (a reverse-acting
    # process fits a negative K)
    K0 = float(coef[1]) or 1e-6
    x0 = [K0, *best, float(coef[0])]
    if kind == "integrating":
        x0.append(u0 + float(coef[2]) / K0)
    big = 1e6 * max(1.0, float(np.max(np.abs(record.pv))))
    lo = [-big, *[h / 100] * (len(best) - 1), 0.0, -big]
    hi = [big, *[100.0 * span] * (len(best) - 1), span / 2, big]
    if kind == "integrating":
        lo.append(-big)
        hi.append(big)
    x0 = [min(max(v, a), b) for v, a, b in zip(x0, lo, hi, strict=True)]

    def residuals(v: Array) -> Array:
        u_ref = float(v[-1]) if kind == "integrating" else u0
        pv0 = float(v[len(best) + 1])
        y = unit_response(kind, [float(d) for d in v[1:len(best) + 1]], x, u_ref)
        return np.asarray(pv0 + v[0] * y - record.pv, dtype=float)

    result = scipy.optimize.least_squares(residuals, np.asarray(x0), bounds=(lo, hi),
                                          x_scale="jac", method="trf")
    found = np.asarray(result.x, dtype=float)
    resid = np.asarray(result.fun, dtype=float)
    n, p = len(resid), len(found)
    rss = float(resid @ resid)
    jac = np.asarray(result.jac, dtype=float)
    variance = rss / max(n - p, 1)
    try:
        cov = np.linalg.inv(jac.T @ jac) * variance
        errors = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        errors = np.full(p, math.inf)
    values = dict(zip(names, (float(v) for v in found), strict=True))
    errs = dict(zip(names, (float(e) for e in errors), strict=True))
    if kind == "sopdt" and values["T2"] > values["T1"]:  # the lags are interchangeable
        values["T1"], values["T2"] = values["T2"], values["T1"]
        errs["T1"], errs["T2"] = errs["T2"], errs["T1"]
    rms = math.sqrt(rss / n)
    bic = n * math.log(max(rss, 1e-300) / n) + p * math.log(n)
    fit = Fit(kind, values, errs, rms, rms / step_size(record), bic, noise_of(record.pv), n,
              values.get("u0", u0), record.pv + resid)
    return fit


def refuse_poor(fit: Fit, record: Record) -> None:
    """Refuse a fit that the record cannot support (:class:`BadData`)."""
    if fit.parameters["K"] <= 0:
        raise BadData(f"the {fit.kind} fit's gain is {fit.parameters['K']:.3g}: pv moves "
                      "against u (a reverse-acting loop: give u as the drive sees it, or "
                      "the output's sign is wrong)")
    after = record.t[-1] - record.first_move()
    L = fit.parameters["L"]
    if after < DEAD_TIMES_IN_RECORD * L or fit.parameters["L"] >= record.span / 2 * 0.999:
        raise BadData(f"the record is too short for the dead time: {after:.3g} s after the "
                      f"output first moved, and the {fit.kind} fit's dead time is "
                      f"{L:.3g} s (the record needs at least {DEAD_TIMES_IN_RECORD:g} of "
                      "them): record for longer (--duration)")
    if fit.fraction > MAX_ERROR_FRACTION:
        raise BadData(f"no model fits the record: the best ({fit.kind}) misses it by "
                      f"{100 * fit.fraction:.0f} % of the step (RMS {fit.rms:.3g}); the loop "
                      "was disturbed during the step, or is none of "
                      f"{', '.join(KINDS)}")
    loose = {k: e for k, e in fit.relative_errors().items() if e > MAX_RELATIVE_ERROR}
    if loose:
        worst = max(loose, key=lambda k: loose[k])
        raise BadData(f"the record does not determine the {fit.kind} model's {worst} "
                      f"({fit.parameters[worst]:.3g} +/- {fit.errors[worst]:.2g}): a larger "
                      "step, or a longer record")


@dataclass(frozen=True)
class Identification:
    """The fits of every model tried and the one chosen (the least BIC)."""

    fits: dict[str, Fit]
    chosen: str

    @property
    def best(self) -> Fit:
        return self.fits[self.chosen]


def identify(record: Record, kinds: Sequence[str] = KINDS) -> Identification:
    """Fit every model of ``kinds`` and choose the one of least BIC; a record no model can
    be fitted to, or whose chosen fit it does not support, is refused (:class:`BadData`)."""
    check(record)
    fits: dict[str, Fit] = {}
    for kind in kinds:
        fits[kind] = fit_model(kind, record)
    candidates = [k for k, f in fits.items()
                  if not (k == "sopdt" and f.parameters["T2"] < record.period / 2)]
    chosen = min(candidates or fits, key=lambda k: fits[k].bic)
    refuse_poor(fits[chosen], record)
    return Identification(fits, chosen)


__all__ = ["BadData", "Fit", "Identification", "fit_model", "identify", "refuse_poor",
           "step_guess"]
