"""Writing a run's recommended values into the machine, and taking them out again.

``carlatune apply RUN_DIR`` writes what the run's gains file recommends
(:func:`carlatune.export.gains`: the tuned values, or the start or baseline values when
the verification trial did not beat them, :mod:`carlatune.recommendation`): every channel
the recommended values write, the parameters' own channels and the derived values
(:func:`carlatune.trial.written_values`), ramped from what the machine holds where
``max_step`` asks, then read back where the medium can. ``apply --undo`` puts back what
the machine held before the last apply.

The driver is the run's, rebuilt from the run directory as ``resume`` rebuilds it
(:func:`carlatune.session.plan_resume`): a dry run's is its simulated plant, a fresh one
that ends with the command, so applying a dry run's values reaches no real machine.

``RUN_DIR/apply.jsonl`` is the record, one fsynced line each: ``before`` (what the machine
held on every channel about to be written, as :class:`carlatune.restore.Before`, and the
values about to go out), written before the first write, so that an apply that fails
part-way can be undone; ``apply`` (its outcome); ``undo`` (the outcome of putting a
``before`` back).
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from carlatune import session
from carlatune.errors import DriverError, SafetyStop, UsageError
from carlatune.journal import append, read_journal
from carlatune.restore import ABS_TOL, REL_TOL, Before, capture, put_back
from carlatune.rundir import RunDir
from carlatune.trial import ramp, written_values

APPLY_JOURNAL = "apply.jsonl"
BEFORE, APPLY, UNDO = "before", "apply", "undo"


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


@dataclass
class Plan:
    """An apply or undo, checked, with the driver built and nothing opened."""

    run: RunDir
    resumed: session.Plan
    #: channel -> the value to write, in the order of the profile's written channels
    targets: dict[str, float]
    #: the recommendation the values come from (the gains file's run.recommendation)
    recommendation: str
    #: for an undo: the ``before`` line it puts back
    undoing: Before | None = None

    @property
    def journal_path(self) -> Path:
        return self.run.path / APPLY_JOURNAL

    @property
    def dry_run(self) -> bool:
        return self.resumed.mode == session.DRY_RUN


def refusal(data: Mapping[str, Any], run_path: Path) -> str | None:
    """Why a gains file's values are not to be applied without ``--force`` (None: they
    are): a run with no verification trial, or one whose tuned values lost to the
    baseline, whose values the machine held already. Start values that beat the tuned
    ones and the baseline were measured in their own trial, as the tuned ones were: they
    are applied as those would be."""
    from carlatune.export import STATES, VERIFIED
    from carlatune.recommendation import BASELINE

    run = data["run"]
    if run["state"] != VERIFIED:
        return (f"{run_path}: the run has no verification trial (run {run['state']}: "
                f"{STATES[run['state']]}); pass --force to apply its values anyway")
    if run.get("recommends") == BASELINE:
        return (f"{run_path}: the gains file recommends {run['recommendation']}: the tuned "
                "values did not beat it; pass --force to apply the baseline values")
    return None


def plan_apply(run_path: Path, *, force: bool = False,
               address: Mapping[str, Any] | None = None) -> Plan:
    """``address``: overrides the address the run recorded (session.plan_resume)."""
    from carlatune.export import gains

    run = RunDir.existing(run_path)
    data = gains(run)
    why = refusal(data, run_path)
    if why is not None and not force:
        raise UsageError(why)
    resumed = session.plan_resume(run_path, address, command="apply")
    profile = resumed.profile
    values = {name: float(p["value"]) for name, p in data["parameters"].items()}
    targets = written_values(profile, values)
    return Plan(run, resumed, targets, str(data["run"].get("recommendation", "")))


def last_before(path: Path) -> Before:
    """The ``before`` line of the last apply in ``path``."""
    records = [r for r in read_journal(path) if r.get("kind") == BEFORE]
    if not records:
        raise UsageError(f"{path}: no apply to undo")
    try:
        return Before.from_record(records[-1]["before"])
    except (KeyError, TypeError, ValueError) as err:
        # an edited or damaged record: what to put back is unknown, so nothing is written
        raise UsageError(f"{path}: the last apply's before line is not a record of what the "
                         f"machine held ({type(err).__name__}: {err}): nothing to undo "
                         "from") from err


def plan_undo(run_path: Path, *, address: Mapping[str, Any] | None = None) -> Plan:
    run = RunDir.existing(run_path)
    before = last_before(run.path / APPLY_JOURNAL)
    resumed = session.plan_resume(run_path, address, command="apply")
    return Plan(run, resumed, dict(before.values), "the values from before the last apply",
                undoing=before)


@dataclass(frozen=True)
class Row:
    """One channel of the confirmation: what it holds now (None: not readable) and what
    goes out."""

    channel: str
    current: float | None
    new: float
    unit: str
    low: float
    high: float


def rows(plan: Plan, before: Before) -> list[Row]:
    driver, profile = plan.resumed.driver, plan.resumed.profile
    units = {p.write: p.unit for p in profile.parameters.values() if p.write is not None}
    out = []
    for channel, value in plan.targets.items():
        ch = driver.inputs[channel]
        current = before.values[channel] if channel in before.read else None
        out.append(Row(channel, current, value, ch.unit or units.get(channel, ""), ch.low,
                       ch.high))
    return out


def held(plan: Plan) -> Before:
    """What the machine holds on the channels about to be written (the driver is open):
    :func:`carlatune.restore.capture` over the profile, cut to those channels."""
    everything = capture(plan.resumed.driver, plan.resumed.profile)
    values = {c: everything.values[c] for c in plan.targets}
    return Before(values, tuple(c for c in everything.read if c in plan.targets))


@dataclass(frozen=True)
class Result:
    verified: tuple[str, ...]
    #: sent, not read back: the medium cannot tell what they hold
    unverified: tuple[str, ...]


def _read_back(plan: Plan, values: Mapping[str, float]) -> tuple[dict[str, float],
                                                                  tuple[str, ...]]:
    """The channels that read back wrong (channel -> what it holds), and those read back."""
    driver = plan.resumed.driver
    readable = [c for c in values if driver.reads_back(c)]
    back = (driver.read_back(readable) if readable else None) or {}
    wrong = {c: v for c, v in back.items()
             if not math.isclose(v, values[c], rel_tol=REL_TOL, abs_tol=ABS_TOL)}
    return wrong, tuple(back)


def apply(plan: Plan, before: Before) -> Result:
    """Journal ``before``, write the targets (ramped from ``before``), read back. The driver
    is open. Raises :class:`DriverError` (the outcome journaled) and :class:`SafetyStop`
    when a channel reads back other than written (naming it)."""
    profile = plan.resumed.profile
    append(plan.journal_path, {"kind": BEFORE, "before": before.record(),
                               "writing": plan.targets, "recommendation": plan.recommendation,
                               "mode": plan.resumed.mode, "started": _now()})
    try:
        ramp(plan.resumed.driver, profile, plan.targets, before.values)
        wrong, back = _read_back(plan, plan.targets)
    except DriverError as err:
        _outcome(plan, APPLY, "failed", str(err), (), ())
        raise
    verified = tuple(c for c in plan.targets if c in back and c not in wrong)
    unverified = tuple(c for c in plan.targets if c not in back)
    if wrong:
        error = "read back " + ", ".join(f"{c} = {v:g} (wrote {plan.targets[c]:g})"
                                         for c, v in wrong.items())
        _outcome(plan, APPLY, "failed", error, verified, unverified)
        raise SafetyStop(f"the values were written but do not read back: {error}; check "
                         f"the machine's settings now (carlatune apply --undo "
                         f"{plan.run.path} puts back what it held)")
    _outcome(plan, APPLY, "ok", None, verified, unverified)
    return Result(verified, unverified)


def undo(plan: Plan, now: Before) -> Result:
    """Put back the last apply's ``before`` (ramped from what the machine holds ``now``),
    read back, journal the outcome. The driver is open."""
    assert plan.undoing is not None
    try:
        outcome = put_back(plan.resumed.driver, plan.resumed.profile, plan.undoing,
                           now.values)
    except DriverError as err:
        _outcome(plan, UNDO, "failed", str(err), (), ())
        raise
    _outcome(plan, UNDO, "ok" if outcome.ok else "failed", outcome.error, outcome.verified,
             outcome.unverified)
    if not outcome.ok:
        raise SafetyStop(f"the values from before the apply were written but do not read "
                         f"back: {outcome.error}; check the machine's settings now")
    return Result(outcome.verified, outcome.unverified)


def _outcome(plan: Plan, kind: str, status: str, error: str | None,
             verified: tuple[str, ...], unverified: tuple[str, ...]) -> None:
    append(plan.journal_path, {"kind": kind, "status": status, "error": error,
                               "written": plan.targets, "verified": list(verified),
                               "unverified": list(unverified), "ended": _now()})
