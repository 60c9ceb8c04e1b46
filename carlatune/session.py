"""Putting a run together: profile -> driver, learner, run directory -> tuner.

This is the core the CLI calls (as black's ``format_file_contents`` under its ``main``):
plain arguments in, a :class:`~carlatune.tuner.Summary` out, errors as exceptions.

numpy, the learners, the loop and the run directory are imported by the functions that use
them: the profile is loaded first, so a misspelled profile name is refused before any of
them loads, and a profile that does not validate before the learners and the loop do
(docs/performance.md, Start-up).
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from carlatune import __version__
from carlatune.address import addressed, flag_of, override
from carlatune.drivers import referenced
from carlatune.drivers.registry import driver_class
from carlatune.errors import UsageError
from carlatune.profile import Profile, load_profile, parse_profile, profile_hash
from carlatune.profile.load import text_hash

if TYPE_CHECKING:
    from carlatune.drivers.base import Driver
    from carlatune.learners.base import Learner
    from carlatune.machinelock import MachineLock
    from carlatune.rundir import RunDir
    from carlatune.tuner import ProgressFn, Summary

DRY_RUN, RUN = "dry-run", "run"


def plant_seed(seed: int) -> int:
    """The simulated plant's seed: derived from the run's seed, independent of the learner's
    stream (so changing one never shifts the other)."""
    import numpy as np

    return int(np.random.SeedSequence([seed, 1]).generate_state(1)[0])


def with_baseline(profile: Profile, baseline: Mapping[str, float] | None) -> Profile:
    if not baseline:
        return profile
    params = {n: dataclasses.replace(p, baseline=float(baseline[n]))
              for n, p in profile.parameters.items()}
    return dataclasses.replace(profile, parameters=params)


def without_owner(profile: Profile) -> Profile:
    """A dry run's profile: no ownership token (``safety.owner``), since a simulated plant
    is the run's own and a field-bus profile's spare register is not simulated."""
    if profile.safety.owner is None:
        return profile
    return dataclasses.replace(profile, safety=dataclasses.replace(profile.safety,
                                                                   owner=None))


def build_driver(profile: Profile, mode: str, seed: int,
                 model: Mapping[str, Any] | None = None) -> Driver:
    """The driver a run uses. A dry run always gets a simulated plant: the profile's own
    (``driver: {sim: ...}``) or, for a field-bus profile, what its ``machine`` names (a
    simulated profile, with its plant options, before a plant: what ``carlatune serve``
    serves under that name). A dry run never opens a real bus. The files it reads are
    reported to :mod:`carlatune.drivers.referenced` (a run directory keeps copies).

    ``model``: the ``driver.sim`` section of a process model (``dry-run --model``,
    :func:`carlatune.process_model.plant_config`), simulated instead of either."""
    from carlatune.drivers.sim.driver import SimDriver
    from carlatune.machines import resolve_machine

    kind, config = profile.driver_kind, profile.driver_config
    if model is not None:
        if mode != DRY_RUN:
            raise UsageError("--model: only a dry run simulates a process model")
        kind, config = "sim", model
    elif mode == DRY_RUN and kind != "sim":
        copy = referenced.copy_of("machine")
        try:
            machine = resolve_machine(profile.machine if copy is None else str(copy),
                                      near=profile.source.parent)
        except UsageError as err:
            raise UsageError(f"{profile.source}: profile {profile.name!r} drives a real "
                             f"machine ({kind}) and its 'machine' ({profile.machine!r}) is "
                             f"not a simulated one: nothing to dry-run against ({err})"
                             ) from err
        if copy is None and machine.profile is not None:
            # its plant options shape the dry run: a file the run refers to, like a map
            referenced.found("machine", machine.profile)
        kind, config = "sim", machine.sim_config()
    cls = SimDriver if kind == "sim" else driver_class(kind)
    try:
        return cls.from_config(config, base_dir=profile.source.parent,
                               seed=plant_seed(seed))
    except UsageError as err:
        raise UsageError(f"{profile.source}: {err}") from err


def check_bus_driver(profile: Profile, mode: str, seed: int) -> None:
    """A dry run rehearses a run: the field-bus driver section it simulates past is checked
    as ``run`` would check it (:func:`carlatune.preflight.preflight`, the ownership token's
    channel included; the map or DBC file read, nothing opened), so that the rehearsal
    refuses what the run would, and, called while :mod:`carlatune.drivers.referenced`
    records, its run directory keeps those files. All but the address, which the run may
    be given on its command line (:data:`carlatune.address.REHEARSAL`)."""
    if mode != DRY_RUN or profile.driver_kind == "sim":
        return
    from carlatune.address import rehearsed
    from carlatune.preflight import preflight

    preflight(profile, build_driver(rehearsed(profile), RUN, seed))


def build_learner(profile: Profile, seed: int, trials: int | None = None,
                  start: Mapping[str, float] | None = None) -> Learner:
    """The profile's learner, told what the loop knows (its hints): the baseline values
    (or ``start``, where the search is to start: ``--start``) and the trial budget
    (``trials``, the profile's ``stop.trials`` when not given). Learners use them only
    where their options say so; see docs/algorithms.md."""
    from carlatune.learners import make_learner

    hints = {"baseline": dict(start if start is not None else profile.baseline),
             "trials": profile.stop.trials if trials is None else trials}
    try:
        return make_learner(profile.learner.type, profile.bounds, seed=seed, hints=hints,
                            **dict(profile.learner.options))
    except (UsageError, ValueError, TypeError) as err:
        raise UsageError(f"{profile.source}: learner: {err}") from err


def default_run_dir(profile: Profile) -> Path:
    from carlatune.rundir import default_path

    return default_path(profile.name)


class MachineLocking:
    """What a plan that drives a machine (a run's, :class:`Plan`; an experiment's,
    :class:`carlatune.experiment.Plan`) takes on it: the lock of
    :mod:`carlatune.machinelock`. The dataclass deriving from it holds the fields."""

    mode: str
    driver: Driver
    run_path: Path
    #: the command the plan is for, as the machine's lock names its holder
    command: str
    _lock: MachineLock | None

    def machine_lock(self) -> contextlib.AbstractContextManager[object]:
        """The lock on the machine: taken before the first read of the machine, held until
        the values from before the run are put back; re-entrant, so a command may take it
        before its confirmation prompt and the run again. Made when first asked for, since
        a plan is built before anything is opened. A dry run's simulated plant is its own,
        as is any machine without a bus address: no lock."""
        if self.mode == DRY_RUN:
            return contextlib.nullcontext()
        if self._lock is None:
            from carlatune.machinelock import lock_for

            self._lock = lock_for(self.driver, run_dir=self.run_path, command=self.command)
            if self._lock is None:
                return contextlib.nullcontext()
        return self._lock


@dataclasses.dataclass
class Plan(MachineLocking):
    """Everything a run needs, built and checked, with nothing opened or written yet."""

    profile: Profile
    mode: str
    seed: int
    trials: int
    driver: Driver
    learner: Learner
    run_path: Path
    meta: dict[str, Any]
    #: the files the profile refers to, by key path, as the driver was built from them
    files: Mapping[str, referenced.Referenced] = dataclasses.field(default_factory=dict)
    #: a resumed run's learning trials done so far (None: a new run)
    done: int | None = None
    #: run, resume or apply
    command: str = RUN
    _lock: MachineLock | None = dataclasses.field(default=None, repr=False)


def plan(profile_ref: str | Path, *, mode: str, trials: int | None = None,
         seed: int | None = None, out: Path | None = None,
         baseline_from: Callable[[Profile], Mapping[str, float]] | None = None,
         model: str | None = None, address: Mapping[str, Any] | None = None,
         start_from: Callable[[Profile], tuple[Mapping[str, float], Mapping[str, Any]]]
         | None = None) -> Plan:
    """``model``: a process model (SPEC or file, :mod:`carlatune.process_model`) a dry run
    simulates under the profile's channel names, recorded in meta.json for ``resume``.
    ``address``: the command line's override of the driver section
    (:mod:`carlatune.address`), recorded in meta.json for ``resume`` and ``apply``.
    ``start_from``: the learner's starting values for the profile and their record
    (``--start``, :mod:`carlatune.identify.start`), recorded in meta.json (``start``)."""
    profile = load_profile(profile_ref)
    profile, address = addressed(profile, address, dry_run=mode == DRY_RUN)
    baseline = baseline_from(profile) if baseline_from is not None else None
    profile = with_baseline(profile, baseline)
    seed = profile.seed if seed is None else seed
    trials = profile.stop.trials if trials is None else trials
    if trials < 1:
        raise UsageError(f"--trials must be at least 1, got {trials}")
    simulated: dict[str, Any] | None = None
    if model is not None:
        from carlatune import process_model

        parsed = process_model.parse_model(model)
        simulated = process_model.plant_config(parsed, profile)
    from carlatune.preflight import preflight

    with referenced.recording() as files:
        check_bus_driver(profile, mode, seed)
        if mode == DRY_RUN:
            profile = without_owner(profile)
        driver = build_driver(profile, mode, seed, simulated)
    preflight(profile, driver)
    start, started = None, None
    if start_from is not None:
        from carlatune.identify.start import takes_a_start

        if not takes_a_start(profile):
            raise UsageError(f"--start: {profile.source}: the learner "
                             f"{profile.learner.type!r} does not start where it is told "
                             "(carla-budget does, unless warm_start is off)")
        values, record = start_from(profile)
        start, started = dict(values), dict(record)
    learner = build_learner(profile, seed, trials, start)
    run_path = out if out is not None else default_run_dir(profile)
    meta = {"mode": mode, "seed": seed, "plant_seed": plant_seed(seed), "trials": trials,
            "profile_name": profile.name, "profile_source": str(profile.source),
            "profile_hash": profile_hash(profile), "version": __version__,
            "baseline": profile.baseline if baseline else None,
            "address": dict(address) if address else None,
            **({"start": started} if started is not None else {}),
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
    if simulated is not None:
        meta["model"] = process_model.meta_record(parsed, simulated)
    return Plan(profile, mode, seed, trials, driver, learner, run_path, meta, dict(files))


def execute(p: Plan, progress: ProgressFn | None = None) -> Summary:
    from carlatune.rundir import RunDir, start_values
    from carlatune.tuner import Tuner

    # the machine first: a second run on it is refused before it makes its run directory
    with p.machine_lock():
        run = RunDir.create(p.run_path, p.profile.text, p.meta, p.files)
        with run, p.driver:
            tuner = Tuner(p.profile, p.driver, p.learner, run, trials=p.trials,
                          progress=progress, start=start_values(p.meta))
            summary = tuner.tune()
    _write_gains(run)
    return summary


def plan_resume(run_path: Path, address: Mapping[str, Any] | None = None, *,
                command: str = "resume") -> Plan:
    """The plan of a run directory's run, its driver built as the run's was (with the
    address it recorded); ``address`` overrides that record for this command only
    (``apply --url ...``: the machine has moved since). ``command``: what the machine's
    lock says it is held for."""
    from carlatune.journal import LEARN, TrialRecord, read_run_journal
    from carlatune.preflight import preflight
    from carlatune.rundir import RunDir, start_values

    run = RunDir.existing(run_path)
    meta = run.meta()
    if meta.get("command") == "identify":
        raise UsageError(f"{run_path}: the record of an identification experiment "
                         "(carlatune identify), not of a tuning run: nothing to resume or "
                         "apply; its model is model.yaml there, or the file --out named")
    profile = with_baseline(_run_profile(run, meta), meta.get("baseline"))
    seed, mode = int(meta["seed"]), str(meta["mode"])
    if address and mode == DRY_RUN:
        raise UsageError(f"{', '.join(map(flag_of, address))}: {run_path} is a dry run: "
                         "its driver is its simulated plant, with no address")
    profile = override(profile, {**(meta.get("address") or {}), **(address or {})})
    if mode == DRY_RUN:
        profile = without_owner(profile)
    model = meta.get("model")
    with referenced.recording(run.copies()):
        driver = build_driver(profile, mode, seed, model["sim"] if model else None)
    preflight(profile, driver)
    start = start_values(meta)
    done = sum(isinstance(r, TrialRecord) and r.kind == LEARN
               for r in read_run_journal(run.journal_path, warn=False,
                                         started=start is not None))
    return Plan(profile, mode, seed, int(meta["trials"]), driver,
                build_learner(profile, seed, int(meta["trials"]), start),
                run_path, meta, done=done, command=command)


def _run_profile(run: RunDir, meta: Mapping[str, Any]) -> Profile:
    """The run's copy of its profile, refused when it is not the text the run began with."""
    text, source = run.profile_text(), run.path / "profile.yaml"
    recorded = meta.get("profile_hash")
    if recorded is not None and text_hash(text) != recorded:
        raise UsageError(f"{source}: edited since the run began (hash {text_hash(text)}, "
                         f"meta.json records {recorded}); a run resumes only with the "
                         "profile it began with")
    return parse_profile(text, source=source)


def execute_resume(p: Plan, progress: ProgressFn | None = None) -> Summary:
    from carlatune.rundir import RunDir, start_values
    from carlatune.tuner import Tuner

    run = RunDir.existing(p.run_path)
    with p.machine_lock(), run, p.driver:
        tuner = Tuner(p.profile, p.driver, p.learner, run, trials=p.trials, progress=progress,
                      start=start_values(p.meta))
        tuner.load_previous()
        summary = tuner.tune()
    _write_gains(run)
    return summary


def _write_gains(run: RunDir) -> None:
    from carlatune.export import export

    export(run.path, "yaml", run.path / "gains.yaml")
