"""``carlatune identify PROFILE``: one experiment on the machine, and the model fitted to it.

The experiment is a trial of the profile, driven as a run drives its trials (the same
driver, preflight, confirmation, envelopes, watchdog and put-back on every way out,
:class:`carlatune.tuner.Tuner`): what the drive holds is read and journaled first; the
drive keeps its own gains (they are written back as read: nothing about the loop
changes); after ``settle`` the recording starts, and at ``at`` seconds the set-point is
stepped (to the value of the profile's first excitation step, or by ``--step`` from what
the drive holds) and held for the rest of the recording; then every written channel is put
back. The controller output ``u`` is recorded, so the model is an open-loop fit of pv on
u (:mod:`carlatune.identify.fit`), whatever the gains did.

``--bump`` (a profile's ``identify.bump``) opens the loop instead: after ``settle`` the
recording starts, the drive's manual output is set to the output it holds and the drive is
switched to manual (two writes, in that order), it is held there for ``hold`` seconds (the
record must show it at rest), and then the manual output is bumped by ``size`` and held.
The mode and output channels are read first with the rest and put back, the mode first
(:meth:`carlatune.profile.Profile.written_channels`); a bump that would leave the output's
limits from what the drive holds is refused after that first read, before any write. The
fit is the same: pv on the recorded u, which is now the bump.

The experiment's record stays in a run-like folder (profile copy, meta.json with
``command: identify``, journal, signals); the model, its fit and the rules' gains go to
``model.yaml`` there or to ``--out FILE.yaml`` (:mod:`carlatune.identify.modelfile`).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from carlatune import __version__
from carlatune.address import addressed
from carlatune.drivers import referenced
from carlatune.errors import CarlatuneError, SafetyStop, UsageError
from carlatune.profile import Profile, load_profile, profile_hash
from carlatune.profile.model import Bump, Excitation
from carlatune.session import DRY_RUN, MachineLocking, build_driver, check_bus_driver, plant_seed

if TYPE_CHECKING:
    from carlatune.drivers.base import Driver
    from carlatune.identify.fit import Identification
    from carlatune.identify.predict import RuleResult
    from carlatune.identify.record import Record
    from carlatune.machinelock import MachineLock
    from carlatune.process_model import ProcessModel
    from carlatune.rundir import RunDir

#: fewest samples recorded before the step (the levels the fit starts from)
SAMPLES_BEFORE = 10
#: readings of the output the drive holds, averaged, before an output bump
OUTPUT_READINGS = 10
MODEL_FILE = "model.yaml"
#: the signals the experiment needs, by the process plant's role names
NEEDED = ("pv", "u")


@dataclass
class Plan(MachineLocking):
    """The experiment, built and checked, with nothing opened or written yet. It takes the
    machine's lock as a run does (:meth:`MachineLocking.machine_lock`): before the
    confirmation, until the values are put back."""

    profile: Profile
    mode: str
    seed: int
    driver: Driver
    run_path: Path
    meta: dict[str, Any]
    #: role -> channel (kp, ki, kd, sp, pv, u, ...)
    roles: dict[str, str]
    #: role -> the profile's signal recording it (pv, u)
    signals: dict[str, str]
    #: the set-point: to this value (the profile's first step), or by ``step`` from what
    #: the drive holds
    target: float | None
    step: float | None
    at: float
    duration: float
    kinds: tuple[str, ...]
    files: Mapping[str, referenced.Referenced] = field(default_factory=dict)
    model_out: Path | None = None
    #: an output bump in manual mode instead of the set-point step (``--bump``)
    bump: Bump | None = None
    command: str = "identify"
    _lock: MachineLock | None = field(default=None, repr=False)

    @property
    def sp(self) -> str:
        return self.roles["sp"]

    @property
    def u(self) -> str:
        """The controller output's channel (what the drive holds is read from it)."""
        return self.roles["u"]

    def step_text(self) -> str:
        if self.bump is not None:
            return (f"{self.bump.output} bumped by {self.bump.size:+g} from the output the "
                    "drive holds")
        if self.target is not None:
            return f"{self.sp} = {self.target:g}"
        assert self.step is not None
        return f"{self.sp} stepped by {self.step:+g} from what the drive holds"

    def shape(self) -> Profile:
        """The experiment's profile before anything is read (the values it will write
        stand in as the profile's): what it writes, in put-back order, for the
        confirmation."""
        from carlatune.restore import profile_values

        held = {**profile_values(self.profile), self.u: 0.0}
        if "sp" in self.roles:
            held.setdefault(self.sp, 0.0)
        return experiment_profile(self, held)


def _first_step(profile: Profile, sp: str) -> Excitation | None:
    steps = [x for x in sorted(profile.trial.excitation, key=lambda x: x.at) if sp in x.write]
    return steps[0] if steps else None


def plan(profile_ref: str | Path, *, mode: str, seed: int | None = None,
         out: Path | None = None, model: str | None = None,
         address: Mapping[str, Any] | None = None, step: float | None = None,
         duration: float | None = None, kinds: Sequence[str] | None = None,
         bump: bool = False) -> Plan:
    """The experiment on ``profile_ref``'s machine (``mode``: run or dry run, ``model``: a
    process model a dry run simulates; ``bump``: the profile's output bump instead of the
    set-point step), checked, with nothing opened or written."""
    profile = load_profile(profile_ref)
    # numpy and scipy load only once the profile is known good (docs/performance.md)
    from carlatune.identify.response import KINDS
    from carlatune.preflight import preflight
    from carlatune.process_model import ProcessModel, channel_roles, parse_model, plant_config

    if profile.trial.start is not None:
        raise profile.error(("trial", "start"), "identify steps the set-point of a drive "
                            "that runs its own PID: its profile has `trial.start: null` "
                            f"(this one starts trials on {profile.trial.start!r})")
    spec = _bump(profile, step) if bump else None
    profile, address = addressed(profile, address, dry_run=mode == DRY_RUN)
    parsed = parse_model(model) if model is not None else None
    roles = channel_roles(parsed or ProcessModel("fopdt", {}), profile)
    signals = _signals(profile, roles)
    rate = profile.trial.sample_rate
    target: float | None = None
    if spec is not None:
        at = max(spec.hold, SAMPLES_BEFORE / rate)
    elif "sp" not in roles:
        raise profile.error(("trial", "excitation"), "identify steps the set-point: no "
                            "excitation writes one (name it with a step, e.g. "
                            "`{at: 2.0, write: {sp: 60.0}}`)")
    else:
        first = _first_step(profile, roles["sp"])
        if step is not None:
            if not (math.isfinite(step) and step != 0):
                raise UsageError(f"--step must be a finite number other than 0, got "
                                 f"{step:g}")
        elif first is not None:
            target = float(first.write[roles["sp"]])
        else:
            raise UsageError(f"{profile.source}: no excitation steps the set-point "
                             f"{roles['sp']!r}: give the step's size with --step")
        at = max(first.at if first is not None else 0.0, SAMPLES_BEFORE / rate)
    length = profile.trial.duration if duration is None else duration
    if not (math.isfinite(length) and length > at + 20.0 / rate):
        raise UsageError(f"--duration: {length:g} s leaves too little after the step at "
                         f"{at:g} s (at least {20.0 / rate:g} s, 20 samples)")
    chosen = tuple(kinds) if kinds else KINDS
    seed = profile.seed if seed is None else seed
    simulated = plant_config(parsed, profile) if parsed is not None else None
    with referenced.recording() as files:
        check_bus_driver(profile, mode, seed)
        driver = build_driver(profile, mode, seed, simulated)
    preflight(profile, driver)
    model_out = out if out is not None and out.suffix in (".yaml", ".yml") else None
    run_path = out if out is not None and model_out is None else _default_dir(profile)
    meta: dict[str, Any] = {
        "command": "identify", "mode": mode, "seed": seed, "plant_seed": plant_seed(seed),
        "trials": 0, "profile_name": profile.name, "profile_source": str(profile.source),
        "profile_hash": profile_hash(profile), "version": __version__,
        "address": dict(address) if address else None,
        "experiment": _experiment_meta(roles, spec, target, step, at, length, chosen),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
    if parsed is not None and simulated is not None:
        from carlatune.process_model import meta_record

        meta["model"] = meta_record(parsed, simulated)
    return Plan(profile, mode, seed, driver, run_path, meta, roles, signals, target, step,
                at, length, chosen, dict(files), model_out, spec)


def _bump(profile: Profile, step: float | None) -> Bump:
    """The profile's output bump, for ``--bump``."""
    if step is not None:
        raise UsageError("--step steps the set-point; --bump bumps the output by "
                         "identify.bump.size instead: give one of them")
    spec = profile.identify.bump
    if spec is None:
        raise profile.error(("identify",), "--bump: the profile names no manual mode: add "
                            "identify.bump (mode, manual, output, size; "
                            "docs/commissioning.md)")
    return spec


def _experiment_meta(roles: Mapping[str, str], spec: Bump | None, target: float | None,
                     step: float | None, at: float, length: float,
                     chosen: Sequence[str]) -> dict[str, Any]:
    if spec is not None:
        return {"kind": "bump", "mode": spec.mode, "manual": spec.manual,
                "output": spec.output, "size": spec.size, "at": at, "duration": length,
                "models": list(chosen)}
    return {"kind": "step", "set_point": roles["sp"], "to": target, "step": step, "at": at,
            "duration": length, "models": list(chosen)}


def _signals(profile: Profile, roles: Mapping[str, str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for role in NEEDED:
        channel = roles.get(role)
        names = [s.name for s in profile.signals.values() if s.read == channel]
        if channel is None or not names:
            what = "process value" if role == "pv" else "controller output"
            raise profile.error(("signals",), f"identify fits the process value on the "
                                f"controller output: the profile records no {what} "
                                f"({role}); add a signal that reads it")
        out[role] = names[0]
    return out


def _default_dir(profile: Profile) -> Path:
    from carlatune.rundir import default_path

    return default_path(f"{profile.name}-identify")


# -- the experiment --------------------------------------------------------------------------
def experiment_profile(p: Plan, held: Mapping[str, float]) -> Profile:
    """The profile of the one trial: the gains as the drive holds them (``held``, by
    channel), the set-point step as the only excitation (or the bump's writes: the manual
    output at what the drive holds, manual mode, the bump), no end condition, no reward
    terms (nothing is learned), no verification."""
    profile = p.profile
    params = {n: dataclasses.replace(q, baseline=float(held.get(q.write, q.baseline)))
              if q.write is not None else q for n, q in profile.parameters.items()}
    excitation: tuple[Excitation, ...]
    if p.bump is not None:
        b, u = p.bump, float(held[p.u])
        # the output first, then the mode: a drive switched to manual holds at once
        # whatever its manual output holds
        excitation = (Excitation(0.0, {b.output: u}), Excitation(0.0, {b.mode: b.manual}),
                      Excitation(p.at, {b.output: u + b.size}))
    else:
        target = p.target if p.target is not None else held[p.sp] + (p.step or 0.0)
        excitation = (Excitation(p.at, {p.sp: float(target)}),)
    trial = dataclasses.replace(profile.trial, duration=p.duration, end_when=(),
                                excitation=excitation)
    return dataclasses.replace(
        profile, parameters=params, trial=trial,
        reward=dataclasses.replace(profile.reward, terms=()),
        stop=dataclasses.replace(profile.stop, trials=0, convergence=None, verify=False))


def _held(p: Plan) -> dict[str, float]:
    """What the drive holds on the gains' and the set-point's channels, where the medium
    can tell (else the profile's values, as a run would put back); for a bump also its
    output, mode and manual output, and the bump is refused if it would leave the
    output's limits (nothing has been written yet)."""
    from carlatune.restore import profile_values

    sp = p.roles.get("sp")
    extra = (p.bump.mode, p.bump.output) if p.bump is not None else ()
    channels = [c for c in (*(q.write for q in p.profile.parameters.values()), sp, *extra)
                if c is not None]
    readable = [c for c in channels if p.driver.reads_back(c)]
    held = dict(profile_values(p.profile))
    held.update(p.driver.read_back(readable) or {} if readable else {})
    if p.bump is not None:
        held[p.u] = _held_output(p)
        _refuse_bump(p, held[p.u])
    return held


def _held_output(p: Plan) -> float:
    """The output the drive holds in automatic: the mean of :data:`OUTPUT_READINGS`
    readings a sample period apart. One reading carries the measurement noise the PID's
    proportional gain passes on; held in manual, its error would move pv as much as the
    error times the process gain, which the fit would take for part of the response."""
    import statistics

    driver, period = p.driver, 1.0 / p.profile.trial.sample_rate
    values: list[float] = []
    for k in range(OUTPUT_READINGS):
        if k:
            driver.clock.sleep(period)
        values.append(float(driver.read([p.u])[p.u]))
    return statistics.fmean(values)


def _refuse_bump(p: Plan, u: float) -> None:
    """A bump from the output ``u`` the drive holds that would leave the manual output's
    limits, or the controller output's range, is refused before the first write."""
    from carlatune.preflight import limits_source

    assert p.bump is not None
    b = p.bump
    path = ("identify", "bump", "size")
    source = limits_source(p.profile, p.driver)
    for channel, ch in ((b.output, p.driver.inputs[b.output]),
                        (p.u, p.driver.outputs.get(p.u))):
        if ch is None:
            continue
        for value, what in ((u, "the output it holds"), (u + b.size, "the bump")):
            if not ch.contains(value):
                raise p.profile.error(path, f"the drive's output {p.u} is {u:g}: {what}, "
                                            f"{b.output} = {value:g}, is outside the limits "
                                            f"of channel {channel!r} [{ch.low:g}, "
                                            f"{ch.high:g}] ({source}); nothing written: a "
                                            "smaller bump, or one the other way")


@dataclass
class Outcome:
    run_path: Path
    record: Record
    held: dict[str, float]
    restored: bool
    unverified: list[str]
    identification: Identification | None = None
    model: ProcessModel | None = None
    rules: list[RuleResult] = field(default_factory=list)
    model_path: Path | None = None


def execute(p: Plan) -> Outcome:
    """Run the experiment (the driver is opened here), fit, and write the model file. A
    record no model fits raises :class:`~carlatune.identify.record.BadData` after the
    values were put back, with no model written."""
    from carlatune.rundir import RunDir

    # the machine first: a run or another experiment on it is refused before this one
    # makes its folder
    with p.machine_lock():
        run = RunDir.create(p.run_path, p.profile.text, p.meta, p.files)
        outcome = _experiment(p, run)
    return _identified(p, outcome)


def _experiment(p: Plan, run: RunDir) -> Outcome:
    from carlatune.session import build_learner
    from carlatune.tuner import Tuner

    with run, p.driver:
        held = _held(p)
        profile = experiment_profile(p, held)
        tuner = Tuner(profile, p.driver, build_learner(profile, p.seed, 1), run, trials=0)
        try:
            summary = tuner.tune()
        except CarlatuneError as err:
            if isinstance(err, UsageError):
                raise
            try:
                reworded = type(err)(f"the identification experiment: {err}")
            except TypeError:  # an error class that takes more than its message
                raise err from None
            raise reworded from err
        if not summary.restored:
            raise SafetyStop(summary.restore_failure or "the values from before the "
                             "experiment could not be put back: check the machine now")
        signals = run.load_signals(0)
    assert signals is not None
    record = _record(p, profile, signals, held)
    return Outcome(p.run_path, record, held, summary.restored, summary.unverified)


def _identified(p: Plan, outcome: Outcome) -> Outcome:
    """The model fitted to the experiment's record, its rules, the model file."""
    from carlatune.identify.fit import identify
    from carlatune.identify.modelfile import model_of, write_model
    from carlatune.identify.predict import rule_results

    record, held = outcome.record, outcome.held
    try:
        outcome.identification = identify(record, p.kinds)
    except UsageError as err:
        raise type(err)(f"{err} (the experiment's record: {p.run_path})") from err
    outcome.model = model_of(outcome.identification, p, record,
                             held.get(p.roles["sp"]) if "sp" in p.roles else None)
    outcome.rules = rule_results(p.profile, outcome.model)
    target = p.model_out if p.model_out is not None else p.run_path / MODEL_FILE
    write_model(target, outcome, p)
    outcome.model_path = target
    return outcome


def _record(p: Plan, profile: Profile, signals: Mapping[str, Any],
            held: Mapping[str, float]) -> Record:
    import numpy as np

    from carlatune.identify.record import Record

    def limits(channel: str) -> tuple[float, float] | None:
        ch = p.driver.outputs.get(channel)
        if ch is None or not (math.isfinite(ch.low) and math.isfinite(ch.high)):
            return None
        return float(ch.low), float(ch.high)

    if p.bump is None:
        step: float | None = float(profile.trial.excitation[0].write[p.sp] - held[p.sp])
    else:
        step = None  # pv's response to the bump is what is to be found
    return Record(np.asarray(signals["t"], dtype=float),
                  np.asarray(signals[p.signals["u"]], dtype=float),
                  np.asarray(signals[p.signals["pv"]], dtype=float),
                  step=step, u_limits=limits(p.roles["u"]),
                  pv_limits=limits(p.roles["pv"]), jumps=(p.at,),
                  rest_key="trial.settle" if p.bump is None else "identify.bump.hold")
