"""One trial: write the candidate, excite, record, score. Pure logic over a driver.

The trial never sleeps on the wall clock itself: it asks the driver's clock, which is
virtual for a simulated plant and real for a machine. Samples are scheduled on a fixed
grid from the trial's start (``k / sample_rate``), so a slow read does not drift the grid,
but each is stamped with the time it was taken on the driver's clock (halfway between
asking and the answer), and the metrics integrate over those times: a slow link's late
samples are scored where they were measured. A sampling that falls further behind its
grid than ``safety.sample_lag`` sample periods (a link too slow for the sample rate) stops
the trial, failed, with the rate it managed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from carlatune.derived import derivation
from carlatune.drivers.base import Driver, machine_seconds
from carlatune.errors import DriverError, SafetyStop, is_link_failure
from carlatune.journal import Status
from carlatune.metrics import METRICS, Sample, gaussian
from carlatune.profile.model import Profile, Term

OK, FAILED, ABORTED = Status.OK, Status.FAILED, Status.ABORTED
#: a sample taken within this many seconds of its place on the grid is stamped with the
#: grid's time: a simulated plant's virtual clock sums its steps in floating point, and its
#: samples, taken exactly on the grid, keep exact times (and an excitation at 2 s its
#: sample at 2 s); a machine's samples are never that punctual
ON_GRID = 1e-6


@dataclass
class TrialResult:
    status: Status
    reward: float | None
    metrics: dict[str, float] = field(default_factory=dict)
    error: str | None = None
    duration: float = 0.0
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    #: what the machine holds for the ramped channels after the trial: the trial's values,
    #: or after a set that failed part-way the set put back (None: not known)
    holding: dict[str, float] | None = None
    #: failed on the link to the machine (connection refused or lost, no answer): an
    #: outage, which may pass, rather than a fault of the candidate
    link_failed: bool = False
    #: the start input may still be high: its drop (``start = 0``) did not reach the
    #: machine, so the next trial drops it first (``start_high`` of :func:`run_trial`)
    start_high: bool = False


def written_values(profile: Profile, candidate: Mapping[str, float]) -> dict[str, float]:
    """The channel values a candidate writes: its parameters and any derived values."""
    out = {p.write: float(candidate[p.name]) for p in profile.parameters.values()
           if p.write is not None}
    for d in profile.derived.values():
        produced = derivation(d.using)(candidate, d.options)
        for output, channel in d.writes.items():
            if output not in produced:
                raise DriverError(f"derivation {d.using!r} gave no output {output!r}")
            out[channel] = float(produced[output])
    return out


def term_key(term: Term) -> str:
    return f"{term.metric}({term.signal})"


def score(profile: Profile, signals: Mapping[str, np.ndarray]) -> tuple[float, dict[str, float]]:
    """The reward and each term's metric value. Raises ValueError for a non-finite reward."""
    t = signals["t"]
    total = 0.0
    metrics: dict[str, float] = {}
    for term in profile.reward.terms:
        mask = t >= term.after
        y = signals[term.signal][mask]
        ref = None
        if term.reference is not None:
            ref = signals[term.reference][mask]
        elif term.setpoint is not None:
            ref = np.full_like(y, term.setpoint)
        if len(y) == 0:
            raise ValueError(f"{term_key(term)}: no samples after {term.after:g} s")
        value = METRICS[term.metric].function(
            Sample(t[mask] - t[mask][0] if term.after else t[mask], y, ref, term.threshold,
                   term.band))
        metrics[term_key(term)] = value
        if term.transform == "gaussian":
            value = gaussian(value, term.target, term.c)
        contribution = term.weight * value
        if not math.isfinite(contribution):
            raise ValueError(f"{term_key(term)} is {value} (never happened or never settled)")
        total += contribution
    return total, metrics


def ramp(driver: Driver, profile: Profile, values: Mapping[str, float],
         previous: Mapping[str, float] | None, *,
         track: dict[str, float] | None = None, undo: bool = True) -> dict[str, float]:
    """Write ``values``; a channel with a ``max_step`` moves there from ``previous`` (what
    the machine holds) in steps no larger than it, one sample period apart (bumpless).
    Returns ``values``, every one of them written. ``track``, if given, is updated with
    every set as it is written, so that a ramp cut short (a signal) leaves where it got to.

    A write the medium splits into several requests can fail part-way and leave a mixed set
    (a new kp with the old ki): then the last set that was written whole is written again
    before the error goes on (``undo``; the restore does not undo, its next attempt writes
    the whole set it is after), and :class:`SetWriteError` says where the machine is."""
    steps = profile.max_steps
    position = dict(previous or {})
    moves = {c: (position[c], v) for c, v in values.items() if c in steps and c in position}
    n = max([math.ceil(abs(b - a) / steps[c] - 1e-9) for c, (a, b) in moves.items()],
            default=0)
    writes = [{c: a + (b - a) * i / n for c, (a, b) in moves.items()} for i in range(1, n)]
    for k, target in enumerate([*writes, dict(values)]):
        try:
            driver.write(target)
        except DriverError as err:
            raise SetWriteError(err, driver, position, undo=undo) from err
        position.update(target)
        if track is not None:
            track.update(target)
        if k < len(writes):
            driver.clock.sleep(1.0 / profile.trial.sample_rate)
    return dict(values)


class SetWriteError(DriverError):
    """A set of values failed part-way; the machine was put back on the last whole set
    (``position``, as far as it is known), or without ``undo`` last held it whole."""

    def __init__(self, err: DriverError, driver: Driver, position: Mapping[str, float], *,
                 undo: bool = True) -> None:
        self.position: dict[str, float] | None = dict(position)
        if not position or not undo:
            super().__init__(str(err))
            return
        try:
            driver.write(position)
            note = "the previous values were written back whole"
        except DriverError as again:
            self.position = None
            note = f"and writing the previous values back failed too: {again}"
        super().__init__(f"{err}; {note}")


def _timed_read(driver: Driver, channels: list[str], watchdog: float | None
                ) -> tuple[dict[str, float], float, float]:
    """The reading, and the driver clock's time when it was asked for and answered."""
    before = driver.clock.now()
    reading = driver.read(channels)
    after = driver.clock.now()
    took = after - before
    if watchdog is not None and took > watchdog:
        # the limit is in machine time, as every duration of a profile (docs/safety.md)
        raise SafetyStop(f"watchdog: a reading took {machine_seconds(driver.clock, took)}, "
                         f"longer than the {watchdog:g} s the profile allows "
                         f"(safety.watchdog)")
    return reading, before, after


def _on_grid(t: float, slot: float) -> float:
    """A time since the trial's start, snapped to ``slot`` when it is that (ON_GRID)."""
    return slot if abs(t - slot) <= ON_GRID else t


def fell_behind(driver: Driver, rate: float, samples: int, elapsed: float,
                limit: float) -> str:
    """The reason a trial is stopped for slow sampling: "sampling fell behind: 0.31 s per
    sample at 10 Hz (4 samples in 1.24 s; ...)"."""
    return (f"sampling fell behind: {machine_seconds(driver.clock, elapsed / samples)} per "
            f"sample at {rate:g} Hz ({samples} sample{'s' * (samples != 1)} in "
            f"{elapsed:.3g} s; safety.sample_lag allows {limit:g} sample "
            f"period{'s' * (limit != 1)} behind the schedule)")


def run_trial(driver: Driver, profile: Profile, values: Mapping[str, float],
              previous: Mapping[str, float] | None = None, *,
              track: dict[str, float] | None = None,
              check: Callable[[], None] | None = None,
              start_high: bool = False) -> TrialResult:
    """Run one trial with the given channel values (``previous``: the values the machine
    holds now, for ramps; ``track``: updated as the ramp writes, see :func:`ramp`;
    ``check``: called before the first write, the run's ownership check; ``start_high``:
    the machine may hold the start input high, the last trial's :attr:`TrialResult.
    start_high`). Driver errors and a sampling that falls behind make a failed trial,
    envelope violations an aborted one; :class:`SafetyStop` and interrupts propagate."""
    trial = profile.trial
    clock = driver.clock
    watchdog = profile.safety.watchdog
    lag = profile.safety.sample_lag
    names = list(profile.signals)
    channels = [profile.signals[n].read for n in names]
    rows: list[list[float]] = []
    times: list[float] = []
    status, error = OK, None
    link_failed = False
    started = False
    high = start_high and trial.start is not None
    t0 = clock.now()
    held: dict[str, float] | None = dict(previous) if previous is not None else None
    try:
        if check is not None:
            check()
        try:
            held = ramp(driver, profile, values, previous, track=track)
        except SetWriteError as err:
            held = err.position
            raise
        if high and trial.start is not None:
            # the last trial's drop of the start edge was lost with the link: writing
            # start = 1 onto a start the machine still holds high is no rising edge, and
            # the machine would go on showing the last trial; drop it first, through the
            # settle (at least a sample period, as at a trial's end, for a polling machine)
            driver.write({trial.start: 0.0})
            high = False
            clock.sleep(max(trial.settle, 1.0 / trial.sample_rate))
        else:
            clock.sleep(trial.settle)
        pending = sorted(trial.excitation, key=lambda x: x.at)
        if trial.start is not None:
            # before the write: a start edge whose answer is lost may be on the machine,
            # so the edge is dropped again on the way out of the trial either way
            started = True
            driver.write({trial.start: 1.0})
        t0 = clock.now()
        period = 1.0 / trial.sample_rate
        armed = [False] * len(trial.end_when)
        n_max = math.floor(trial.duration * trial.sample_rate + 1e-9) + 1
        for k in range(n_max):
            slot = k * period
            # a timed write goes out once its time has come on the clock, late samples or not
            now = _on_grid(clock.now() - t0, slot)
            while pending and pending[0].at <= now + 1e-12:
                driver.write(pending.pop(0).write)
            reading, asked, answered = _timed_read(driver, channels, watchdog)
            row = [reading[c] for c in channels]
            t = _on_grid((asked + answered) / 2 - t0, slot)
            times.append(t)
            rows.append(row)
            out = _outside_envelope(profile, names, row)
            if out is not None:
                status, error = ABORTED, out
                break
            late = answered - t0 - slot
            if lag is not None and late > lag * period + ON_GRID:
                status = FAILED
                error = fell_behind(driver, trial.sample_rate, k + 1, answered - t0, lag)
                break
            # an end condition marks an event of this trial: one that already holds when the
            # trial starts (a `done` flag left set by the previous trial, still reported by a
            # machine that has not yet answered the start edge, as a bus's latency allows)
            # only counts once it has been seen not to hold
            holding = [e.holds(t, row[names.index(e.signal)]) for e in trial.end_when]
            if k > 0 and any(h and a for h, a in zip(holding, armed, strict=True)):
                break
            armed = [a or not h for h, a in zip(holding, armed, strict=True)]
            if k + 1 < n_max:
                clock.sleep(t0 + (k + 1) * period - clock.now())
        else:
            if trial.end_when and not any(armed):
                # the end flag was never seen clear: the recording shows the previous
                # trial (a missed start edge) or only this one's end (late readings)
                status = FAILED
                error = ("the end condition held at every sample from the start edge on "
                         "and was never seen clear: the machine missed the start edge, or "
                         "its readings came too late to see this trial")
    except DriverError as err:
        status, error, link_failed = FAILED, str(err), is_link_failure(err)
    finally:
        if started and trial.start is not None:
            try:
                driver.write({trial.start: 0.0})
                # hold the low level for a sample period, so that the next trial's rising
                # edge is seen even by a machine that polls its inputs (as a PLC scans)
                clock.sleep(1.0 / trial.sample_rate)
            except DriverError as err:
                high = True
                if status == OK:
                    status, error, link_failed = FAILED, str(err), is_link_failure(err)
    if status == ABORTED and profile.safety.abort_writes:
        try:
            driver.write(profile.safety.abort_writes)
        except DriverError as err:
            error = f"{error}; then the abort writes failed: {err}"
    duration = clock.now() - t0
    signals = {"t": np.asarray(times, dtype=float)}
    data = np.asarray(rows, dtype=float).reshape(len(rows), len(names))
    for i, name in enumerate(names):
        signals[name] = data[:, i]
    result = TrialResult(status, None, error=error, duration=duration, signals=signals,
                         holding=held, link_failed=link_failed, start_high=high)
    if status == OK:
        try:
            result.reward, result.metrics = score(profile, signals)
        except ValueError as err:
            result.status, result.error = FAILED, f"reward: {err}"
    if trial.rest:
        clock.sleep(trial.rest)
    return result


def _outside_envelope(profile: Profile, names: list[str], row: list[float]) -> str | None:
    for name, value in zip(names, row, strict=True):
        s = profile.signals[name]
        if s.low is not None and value < s.low:
            return f"signal {name!r} = {value:g} fell below its envelope {s.low:g}"
        if s.high is not None and value > s.high:
            return f"signal {name!r} = {value:g} rose above its envelope {s.high:g}"
    return None


__all__ = ["ABORTED", "FAILED", "OK", "SetWriteError", "TrialResult", "fell_behind", "ramp",
           "run_trial", "score", "written_values"]
