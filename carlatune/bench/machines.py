"""``carlatune bench machines``: dry runs of every built-in simulated profile over seeds.

Each run is a real dry run, as ``carlatune dry-run`` makes it (:func:`carlatune.session.plan`
and :func:`~carlatune.session.execute` into a temporary run directory), observed trial by
trial through the tuner's progress hook.
Each machine is scored by the quantities its criterion names, against the
references of :mod:`carlatune.bench.references`:

- linear motor (time, position): share of high rewards per block of trials, distance of the
  policy to the day's optimal stroke;
- tractor: learned slip against the plant's true one; area between path and reference per
  turn after learning against the best fixed slip factor's (the same plant, same seed);
- wire winder (flat, round): share of turns whose true edge flatness lies inside the
  acceptance band (half a wire diameter; one diameter shown too), per flange, and how far
  the turning points are from the flat-winding ones as they drift;
- reservoirs: the joint action each ESCARLA phase converged to, and which corner it is;
- double integrator, DC motor: the tuned gains' episode cost over the LQR's;
- FOPDT loop: the tuned PID's reward against SIMC and Ziegler-Nichols on the profile's
  own reward;
- the pid-loop templates' simulated drive (the process plant): the tuned PID's reward
  against the baseline it starts from and SIMC's, on the profile's own reward.

Tables give the median and the quartiles over seeds (``--json``: every seed's values too).
"""

from __future__ import annotations

import dataclasses
import json
import math
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import click
import numpy as np

from carlatune.bench.executor import run_jobs
from carlatune.bench.learners import table
from carlatune.drivers.sim.driver import SimDriver
from carlatune.drivers.sim.plant import Plant
from carlatune.errors import UsageError
from carlatune.journal import TrialRecord
from carlatune.profile import Profile, load_profile
from carlatune.session import DRY_RUN, build_driver, build_learner, execute, plan
from carlatune.trial import run_trial, written_values
from carlatune.tuner import LEARN, VERIFY, Tuner

Value = float | str


#: learning trials between the recommendations a run records (the state-feedback scores
#: read the cost of the recommended gains at these trials)
RECOMMEND_EVERY = 10


@dataclass
class Observed:
    """What one dry run showed, trial by trial (learning trials only, in order)."""

    rewards: list[float] = field(default_factory=list)
    candidates: list[dict[str, float]] = field(default_factory=list)
    #: the learner's recommendation after learning trial k, every RECOMMEND_EVERY trials
    #: and after the last (a recommendation can cost as much as a trial: ESCARLA's)
    recommended: dict[int, dict[str, float]] = field(default_factory=dict)
    readings: list[dict[str, float]] = field(default_factory=list)
    policy: dict[int, dict[str, dict[str, float]]] = field(default_factory=dict)
    verify_reward: float | None = None
    verify_candidate: dict[str, float] = field(default_factory=dict)
    phases: list[dict[str, Any]] = field(default_factory=list)
    seed: int = 0

    @property
    def final(self) -> dict[str, float]:
        """The recommendation after the last learning trial."""
        return self.recommended[max(self.recommended)]


@dataclass(frozen=True)
class Case:
    profile: str
    trials: int
    quick_trials: int
    criterion: str
    summarize: Callable[[Profile, Plant, Observed, int], dict[str, Value]]
    channels: tuple[str, ...] = ()
    policy_at: tuple[int, ...] = ()


def _clean(x: Any) -> Any:
    """JSON-ready: NaN and infinities become null."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, Mapping):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    return x


def _share(values: Sequence[float], test: Callable[[float], bool]) -> float:
    return float(np.mean([test(v) for v in values])) if values else math.nan


def _block(values: Sequence[float], first: int, last: int) -> list[float]:
    """Trials ``first`` to ``last`` (1-based, inclusive), clipped to what ran."""
    return list(values[first - 1:last])


# -- linear motor --------------------------------------------------------------------------------
HIGH = 0.5  # a "high" reward: more than half the best


def _linear_motor(task: str) -> Callable[[Profile, Plant, Observed, int], dict[str, Value]]:
    from carlatune.bench.references import linear_motor_optimal_stroke
    from carlatune.drivers.sim.linear_motor import LinearMotor

    def summarize(profile: Profile, plant: Plant, obs: Observed, trials: int) -> dict[str, Value]:
        assert isinstance(plant, LinearMotor)
        target = profile.reward.terms[0].target if task == "time" else 0.3
        best = linear_motor_optimal_stroke(plant, task, target)
        out: dict[str, Value] = {"optimal stroke": best}
        for a in range(1, trials + 1, 50):
            b = min(a + 49, trials)
            out[f"high rewards {a}-{b}"] = _share(_block(obs.rewards, a, b), lambda r: r >= HIGH)
        for k, pol in sorted(obs.policy.items()):
            out[f"|policy mean - optimum| @{k}"] = abs(pol["stroke"]["mean"] - best)
            out[f"policy std @{k}"] = pol["stroke"]["std"]
        out["|recommended - optimum|"] = abs(obs.final["stroke"] - best)
        out["verify reward"] = obs.verify_reward if obs.verify_reward is not None else math.nan
        return out

    return summarize


# -- tractor -------------------------------------------------------------------------------------
#: the coarse grid of fixed slip factors, then a fine one around the best of it: a learner that
#: lands between two coarse points must beat the best slip a careful manual search would find
COARSE_SLIPS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
FINE_STEP, FINE_SPAN = 0.02, 0.1
FIXED_TURNS = 12


def _fixed_areas(profile: Profile, seed: int, candidate: Mapping[str, float],
                 turns: int) -> list[float]:
    """Area per turn of the tractor driving ``turns`` turns with fixed values."""
    driver = build_driver(profile, DRY_RUN, seed)
    areas = []
    with driver:
        held: dict[str, float] | None = None
        values = written_values(profile, candidate)
        for _ in range(turns):
            result = run_trial(driver, profile, values, held)
            held = values
            areas.append(float(result.signals["area"][-1]))
    return areas


def _held_area(profile: Profile, seed: int, candidate: Mapping[str, float]) -> float:
    """Median area per turn with ``candidate`` held, the first two turns left out while the
    tractor comes onto the path."""
    return float(np.median(_fixed_areas(profile, seed, candidate, FIXED_TURNS)[2:]))


def best_fixed_slip(profile: Profile, seed: int) -> tuple[float, dict[float, float]]:
    """The fixed slip factor with the least area per turn on this seed's plant: the best of
    the coarse grid, then of a grid of ``FINE_STEP`` within ``FINE_SPAN`` of it; and the
    area of every slip tried."""
    areas = {s: _held_area(profile, seed, {"slip": s}) for s in COARSE_SLIPS}
    coarse = min(areas, key=lambda s: areas[s])
    low, high = profile.parameters["slip"].low, profile.parameters["slip"].high
    steps = round(FINE_SPAN / FINE_STEP)
    for k in range(-steps, steps + 1):
        s = round(coarse + k * FINE_STEP, 6)
        if low <= s <= high and s not in areas:
            areas[s] = _held_area(profile, seed, {"slip": s})
    return min(areas, key=lambda s: areas[s]), areas


def _tractor(direct: bool) -> Callable[[Profile, Plant, Observed, int], dict[str, Value]]:
    from carlatune.drivers.sim.tractor import Tractor

    def summarize(profile: Profile, plant: Plant, obs: Observed, trials: int) -> dict[str, Value]:
        assert isinstance(plant, Tractor)
        area = [r["area"] for r in obs.readings]
        after = _block(area, trials // 2 + 1, trials)
        # the best fixed slip factor on this seed's plant (the slip profile with the slip
        # held: feed-forward and eq 6.14 gains), with this run's plant options
        slip_profile = dataclasses.replace(load_profile("tractor"),
                                           driver_config=profile.driver_config)
        best_slip, fixed = best_fixed_slip(slip_profile, obs.seed)
        out: dict[str, Value] = {"true slip": plant.true_slip}
        if not direct:
            learned_slip = obs.final["slip"]
            out["learned slip"] = learned_slip
            out["|learned - true|"] = abs(learned_slip - plant.true_slip)
            out["|learned - best fixed|"] = abs(learned_slip - best_slip)
        # after learning: the recommended values held for as many turns as the fixed slips
        learned = _held_area(profile, obs.seed, obs.final)
        out[f"area per turn, trials {trials // 2 + 1}-{trials} (m^2)"] = float(np.median(after))
        out["area per turn, learned values held (m^2)"] = learned
        true_key = round(plant.true_slip, 6)
        out["area per turn, true slip held (m^2)"] = (
            fixed[true_key] if true_key in fixed
            else _held_area(slip_profile, obs.seed, {"slip": plant.true_slip}))
        out["area per turn, best fixed slip (m^2)"] = fixed[best_slip]
        out["best fixed slip"] = best_slip
        out["area ratio learned / best fixed"] = learned / fixed[best_slip]
        return out

    return summarize


# -- wire winder ---------------------------------------------------------------------------------
# The acceptance band of the edges' flatness, in wire diameters (docs/machines/wire-winder.md):
# a precision winding keeps each layer's edge within half a wire of the centre's level, beyond
# which the next layer's wire at the flange no longer lies in the groove of the one below and
# climbs a hill or drops into a valley; one whole diameter (a turn missing or doubled at the
# flange) is shown too.
BAND_WIRES = 0.5
LOOSE_BAND_WIRES = 1.0


def _wire_winder(profile: Profile, plant: Plant, obs: Observed, trials: int) -> dict[str, Value]:
    from carlatune.drivers.sim.wire_winder import WireWinder

    assert isinstance(plant, WireWinder)
    settled = trials // 3 + 1
    late = obs.readings[settled - 1:]
    out: dict[str, Value] = {}
    sizes = {side: [abs(r[f"edge_{side}"]) for r in late] for side in ("left", "right")}
    for wires in (BAND_WIRES, LOOSE_BAND_WIRES):
        band = wires * plant.wire
        for side, size in sizes.items():
            # band.__gt__: inside when the edge's size is below the band
            out[f"in +-{band:g} mm, {side} (trials {settled}-{trials})"] = _share(
                size, band.__gt__)
    gaps: dict[str, list[float]] = {"left": [], "right": []}
    for cand, r in zip(obs.candidates[settled - 1:], late, strict=True):
        left, right = plant.optimal_turns(r["layer"])
        gaps["left"].append(cand["left_turn"] - left)
        gaps["right"].append(cand["right_turn"] - right)
    for side in ("left", "right"):
        out[f"turn - optimum, {side} (mm, median)"] = float(np.median(gaps[side]))
        out[f"|turn - optimum|, {side} (mm, median)"] = float(np.median(np.abs(gaps[side])))
    # the drift from the settled trials to the fullest bobbin (a full one is replaced)
    layers = [r["layer"] for r in obs.readings]
    full = settled - 1 + int(np.argmax(layers[settled - 1:]))
    early = slice(settled - 1, settled + 19)
    late_w = slice(max(settled - 1, full - 19), full + 1)
    out["optimum drift, left (mm)"] = (plant.optimal_turns(layers[full])[0]
                                       - plant.optimal_turns(layers[settled - 1])[0])
    out["turn drift, left (mm)"] = (float(np.median([c["left_turn"] for c in
                                                     obs.candidates[late_w]]))
                                    - float(np.median([c["left_turn"] for c in
                                                       obs.candidates[early]])))
    return out


# -- reservoirs ----------------------------------------------------------------------------------
CORNERS = {"(0,1)": (0.0, 1.0), "(1,0)": (1.0, 0.0), "(1,1)": (1.0, 1.0), "(0,0)": (0.0, 0.0)}
#: a phase ended at a corner when both targets lie within this of it
CORNER_TOLERANCE = 0.2
EQUILIBRIA = ("(0,1)", "(1,0)")


def corner(action: Mapping[str, float], tolerance: float = CORNER_TOLERANCE) -> str:
    """The corner of the target square the joint action lies at, or ``interior``."""
    x, y = action["target1"], action["target2"]
    for name, (cx, cy) in CORNERS.items():
        if abs(x - cx) <= tolerance and abs(y - cy) <= tolerance:
            return name
    return "interior"


def _reservoirs(profile: Profile, plant: Plant, obs: Observed, trials: int) -> dict[str, Value]:
    out: dict[str, Value] = {}
    where: list[str] = []
    for ph in obs.phases:
        k = ph["phase"]
        where.append(corner(ph["action"]))
        out[f"phase {k}: where"] = where[-1]
        out[f"phase {k}: target1"] = ph["action"]["target1"]
        out[f"phase {k}: target2"] = ph["action"]["target2"]
        out[f"phase {k}: mean cost"] = -ph["average_reward"]
        out[f"phase {k}: trials"] = float(ph["trials"])
        out[f"phase {k}: converged"] = "yes" if ph["converged"] else "no"
    # Table 6.3's claim: one equilibrium in the first phase, the other in the second
    out["one equilibrium per phase"] = "yes" if sorted(where[:2]) == sorted(EQUILIBRIA) \
        else "no"
    return out


# -- state feedback ------------------------------------------------------------------------------
def _state_feedback(profile: Profile, plant: Plant, obs: Observed, trials: int) -> dict[str, Value]:
    from carlatune.bench.references import lqr_reference
    from carlatune.drivers.sim.state_feedback import StateFeedbackPlant

    assert isinstance(plant, StateFeedbackPlant)
    lqr = lqr_reference(plant).best_cost
    out: dict[str, Value] = {"LQR cost": lqr}
    within: float = math.nan
    for k in range(RECOMMEND_EVERY, trials + 1, RECOMMEND_EVERY):
        rec = obs.recommended[k]
        ratio = plant.episode_cost(rec["k1"], rec["k2"]) / lqr
        if k % 100 == 0 or k == trials:
            out[f"cost / LQR @{k}"] = ratio
        if math.isnan(within) and ratio <= 1.05:
            within = float(k)
    rec = obs.final
    out["k1"], out["k2"] = rec["k1"], rec["k2"]
    out["first trial within 5 %"] = within
    out["within 5 % by the end"] = "yes" if plant.episode_cost(rec["k1"], rec["k2"]) \
        <= 1.05 * lqr else "no"
    return out


# -- FOPDT loop ----------------------------------------------------------------------------------
def _profile_reward(profile: Profile, seed: int, candidate: Mapping[str, float]) -> float:
    """The profile's reward of fixed gains: the second of two trials from the operating point
    (the first brings the loop to where these gains hold it)."""
    driver = build_driver(profile, DRY_RUN, seed)
    values = written_values(profile, candidate)
    with driver:
        run_trial(driver, profile, values, None)
        result = run_trial(driver, profile, values, values)
    return result.reward if result.reward is not None else math.nan


def _fopdt(profile: Profile, plant: Plant, obs: Observed, trials: int) -> dict[str, Value]:
    from carlatune.bench.references import fopdt_simc_gains, fopdt_ziegler_nichols_gains
    from carlatune.drivers.sim.fopdt_pid import FopdtPid

    assert isinstance(plant, FopdtPid)
    tuned = obs.final

    # the rules' gains as computed (the machine's channels take them even where they lie
    # outside the profile's tuning bounds)
    rules = {"tuned": tuned, "SIMC": fopdt_simc_gains(plant),
             "Ziegler-Nichols": fopdt_ziegler_nichols_gains(plant)}
    out: dict[str, Value] = {}
    scores = {}
    for name, gains in rules.items():
        scores[name] = _profile_reward(profile, obs.seed, gains)
        out[f"reward, {name}"] = scores[name]
    for n in profile.parameters:
        out[f"tuned {n}"] = tuned[n]
    out["tuned beats SIMC"] = "yes" if scores["tuned"] > scores["SIMC"] else "no"
    out["tuned beats Ziegler-Nichols"] = "yes" if scores["tuned"] > scores["Ziegler-Nichols"] \
        else "no"
    return out


def _process(profile: Profile, plant: Plant, obs: Observed, trials: int) -> dict[str, Value]:
    from carlatune.bench.references import process_simc_gains
    from carlatune.drivers.sim.process import Process

    assert isinstance(plant, Process)
    tuned = obs.final
    rules = {"tuned": tuned, "baseline": dict(profile.baseline),
             "SIMC": process_simc_gains(plant)}
    scores = {name: _profile_reward(profile, obs.seed, gains) for name, gains in rules.items()}
    out: dict[str, Value] = {f"reward, {name}": score for name, score in scores.items()}
    for n in profile.parameters:
        out[f"tuned {n}"] = tuned[n]
    out["tuned beats the baseline"] = "yes" if scores["tuned"] > scores["baseline"] else "no"
    out["tuned beats SIMC"] = "yes" if scores["tuned"] > scores["SIMC"] else "no"
    return out


CASES: dict[str, Case] = {c.profile: c for c in (
    Case("linear-motor", 150, 20, "after 100 trials most rewards high, policy near the "
         "optimal stroke", _linear_motor("time"), policy_at=(50, 100, 150)),
    Case("linear-motor-position", 300, 20, "converges too, slower",
         _linear_motor("position"), policy_at=(100, 200, 300)),
    Case("tractor", 200, 6, "learned slip near the true one; area per turn no worse than the "
         "best fixed slip's", _tractor(direct=False), channels=("area",)),
    Case("tractor-pid", 200, 6, "area per turn against the best fixed slip's eq 6.14 gains",
         _tractor(direct=True), channels=("area",)),
    Case("wire-winder", 300, 20, "flatness inside the band most of the time on both flanges",
         _wire_winder, channels=("edge_left", "edge_right", "layer")),
    Case("wire-winder-round", 300, 20, "inside the band, following the drift",
         _wire_winder, channels=("edge_left", "edge_right", "layer")),
    Case("reservoirs", 10200, 30, "one equilibrium per phase, (0,1) and (1,0) about half and "
         f"half (thesis Table 6.3); a corner: both targets within {CORNER_TOLERANCE} of it",
         _reservoirs),
    Case("double-integrator", 300, 20, "episode cost within 5 % of the LQR's in 300 episodes",
         _state_feedback),
    Case("dc-motor", 300, 20, "episode cost within 5 % of the LQR's in 300 episodes",
         _state_feedback),
    Case("fopdt-pid", 300, 10, "tuned PID beats SIMC and Ziegler-Nichols on the profile's "
         "reward", _fopdt),
    Case("pid-loop-sim", 30, 10, "in the template's 30 trials the tuned PID beats the "
         "baseline on the profile's reward", _process),
)}


def run_case(name: str, seed: int, trials: int,
             source: str | Path | None = None) -> dict[str, Any]:
    """One dry run of built-in profile ``name`` (or of the variant of it in file ``source``,
    scored the same way); its scores and wall time."""
    case = CASES[name]
    obs = Observed(seed=seed)
    policy_at = set(case.policy_at)

    def watch(rec: TrialRecord, tuner: Tuner) -> None:
        if rec.kind == LEARN:
            reward = rec.measured_reward
            obs.rewards.append(math.nan if reward is None else float(reward))
            obs.candidates.append(dict(rec.candidate))
            if rec.trial % RECOMMEND_EVERY == 0:
                obs.recommended[rec.trial] = tuner.learner.recommend()
            if case.channels:
                obs.readings.append(dict(tuner.driver.read(list(case.channels))))
            if rec.trial in policy_at:
                obs.policy[rec.trial] = tuner.learner.policy()
        elif rec.kind == VERIFY:
            obs.verify_reward = rec.measured_reward
            obs.verify_candidate = dict(rec.candidate)

    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="carlatune-bench-") as tmp:
        p = plan(source if source is not None else name, mode=DRY_RUN, trials=trials,
                 seed=seed, out=Path(tmp) / "run")
        execute(p, progress=watch)
        # the verification trial is not told to the learner: this is its answer after the
        # last learning trial
        obs.recommended[len(obs.rewards)] = p.learner.recommend()
        phases = getattr(p.learner, "phases", None)
        obs.phases = list(phases()) if callable(phases) else []
        assert isinstance(p.driver, SimDriver)
        scores = case.summarize(p.profile, p.driver.plant, obs, trials)
    return {"profile": name, "seed": seed, "trials": trials,
            "seconds": time.perf_counter() - start, "scores": scores}


def _job(args: tuple[str, int, int, str | None]) -> dict[str, Any]:
    return run_case(*args)


def variant(name: str, learner: Mapping[str, Any] | None, directory: Path,
            plant_options: Mapping[str, Any] | None = None) -> Path:
    """Built-in profile ``name`` with its ``learner`` section replaced and/or
    ``plant_options`` merged into its simulated plant's options, written into ``directory``
    under the same file name (so it is scored as the machine it varies)."""
    import yaml

    from carlatune.profile.load import resolve

    doc = yaml.safe_load(resolve(name).read_text())
    if learner is not None:
        doc["learner"] = dict(learner)
    if plant_options is not None:
        try:  # an unknown plant option fails here, before any worker starts
            doc["driver"]["sim"] = with_plant_options(doc["driver"]["sim"], plant_options)
        except UsageError as err:
            raise UsageError(f"--plant-options on {name}: {err}") from None
    path = directory / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    try:  # a bad learner fails here, before any worker starts
        build_learner(load_profile(path), seed=0)
    except UsageError as err:
        # the file is a temporary copy: name what the user typed and the profile instead
        detail = str(err).removeprefix(f"{path}: ").removeprefix(f"{path}:")
        kind = (learner or {}).get("type", load_profile(path).learner.type)
        raise UsageError(f"--learner {kind} on {name}: {detail}") from None
    return path


def with_plant_options(config: Mapping[str, Any],
                       plant_options: Mapping[str, Any]) -> dict[str, Any]:
    """A simulated driver's configuration with ``plant_options`` merged into its plant's
    options; an unknown or bad option is refused here (UsageError), before any trial."""
    from carlatune.drivers.sim.plant import make_plant

    out = dict(config)
    out["options"] = {**(config.get("options") or {}), **plant_options}
    make_plant(str(out["plant"]), **out["options"])
    return out


def json_object(flag: str, text: str | None) -> dict[str, Any] | None:
    """The JSON object given to option ``flag`` (None when not given); bad input is one
    clear error naming the option."""
    if text is None:
        return None
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(f"{flag}: not JSON ({exc.msg}): {text!r}") from None
    if not isinstance(value, dict):
        raise UsageError(f"{flag}: a JSON object is needed, got {text!r}")
    return value


def _learner_override(kind: str | None, options: str | None) -> dict[str, Any] | None:
    if kind is None:
        if options is not None:
            raise UsageError("--learner-options needs --learner")
        return None
    return {"type": kind, "options": json_object("--learner-options", options) or {}}


def aggregate(runs: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per score: median and quartiles of the numbers, or counts of the categories."""
    keys: list[str] = []
    for r in runs:
        keys += [k for k in r["scores"] if k not in keys]
    out: dict[str, dict[str, Any]] = {}
    for k in keys:
        vals = [r["scores"][k] for r in runs if k in r["scores"]]
        if all(isinstance(v, str) for v in vals):
            counts: dict[str, int] = {}
            for v in vals:
                counts[v] = counts.get(v, 0) + 1
            out[k] = {"counts": dict(sorted(counts.items())), "n": len(vals)}
        else:
            arr = np.array([float(v) for v in vals], dtype=float)
            arr = arr[~np.isnan(arr)]
            if len(arr) == 0:
                out[k] = {"median": None, "q1": None, "q3": None, "n": 0}
                continue
            q1, med, q3 = np.percentile(arr, [25, 50, 75])
            out[k] = {"median": float(med), "q1": float(q1), "q3": float(q3), "n": len(arr)}
    return out


def _cell(stat: Mapping[str, Any]) -> list[Any]:
    if "counts" in stat:
        return [", ".join(f"{k}: {v}" for k, v in stat["counts"].items()), "", ""]
    return [stat["median"], stat["q1"], stat["q3"]]


def report(results: Mapping[str, Mapping[str, Any]]) -> str:
    parts = []
    for name, res in results.items():
        rows = [[k, *_cell(s)] for k, s in res["scores"].items()]
        rows.append(["seconds per run", *_cell(res["seconds"])])
        parts.append(table(f"\n{name}: {res['seeds']} seeds x {res['trials']} trials "
                           f"({CASES[name].criterion})",
                           ["score", "median", "q1", "q3"], rows))
    return "\n".join(parts)


@click.command("machines")
@click.option("--seeds", type=click.IntRange(1), default=None,
              help="Seeds per machine (0, 1, ...).  [default: 20; --quick: 2]")
@click.option("--trials", type=click.IntRange(1), default=None,
              help="Learning trials per run (default: each machine's own).")
@click.option("--only", multiple=True, metavar="NAME",
              help="Only this built-in profile (repeatable).")
@click.option("--quick", is_flag=True, help="A smoke test: 2 seeds, a few trials.")
@click.option("--jobs", type=click.IntRange(1), default=2, show_default=True,
              help="Worker processes.")
@click.option("--learner", "learner_kind", metavar="KIND", default=None,
              help="Run every selected profile with this learner instead of its own.")
@click.option("--learner-options", metavar="JSON", default=None,
              help='Options of --learner, a JSON object (e.g. \'{"spread_end": 0.02}\').')
@click.option("--plant-options", metavar="JSON", default=None,
              help="Merged into every selected profile's plant options, a JSON object "
                   "(e.g. '{\"steer_lag\": 0.3}').")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
def command(seeds: int | None, trials: int | None, only: tuple[str, ...], quick: bool,
            jobs: int, learner_kind: str | None, learner_options: str | None,
            plant_options: str | None, as_json: bool) -> None:
    """Dry runs of every built-in simulated machine over seeds, scored against references."""
    from carlatune.drivers.base import suggest

    for name in only:
        if name not in CASES:
            raise UsageError(f"--only: no machine profile {name!r}{suggest(name, CASES)}; "
                             f"known: {', '.join(CASES)}")
    names = list(only) or list(CASES)
    n_seeds = seeds if seeds is not None else (2 if quick else 20)
    per = {n: trials if trials is not None else
           (CASES[n].quick_trials if quick else CASES[n].trials) for n in names}
    override = _learner_override(learner_kind, learner_options)
    plant = json_object("--plant-options", plant_options)
    for n in names:
        load_profile(n)  # a broken profile fails here, once, before any worker starts
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="carlatune-variants-") as tmp:
        sources = {n: str(variant(n, override, Path(tmp), plant))
                   if override is not None or plant is not None else None for n in names}
        jobs_list = [(n, s, per[n], sources[n]) for n in names for s in range(n_seeds)]
        done = run_jobs(_job, jobs_list, jobs)
    results: dict[str, dict[str, Any]] = {}
    for n in names:
        runs = [r for r in done if r["profile"] == n]
        results[n] = {"seeds": n_seeds, "trials": per[n],
                      "scores": aggregate(runs),
                      "seconds": aggregate([{"scores": {"s": r["seconds"]}} for r in runs])["s"],
                      "runs": [{"seed": r["seed"], "seconds": r["seconds"],
                                "scores": r["scores"]} for r in runs]}
    wall = time.perf_counter() - started
    if as_json:
        click.echo(json.dumps(_clean({"settings": {"seeds": n_seeds, "jobs": jobs,
                                                    "quick": quick, "learner": override,
                                                    "plant_options": plant},
                                      "wall_seconds": wall, "machines": results}), indent=1))
    else:
        changed = {k: v for k, v in (("learner", override), ("plant options", plant)) if v}
        if changed:  # a variant's tables must say what was varied
            click.echo("variant: " + "; ".join(f"{k} {json.dumps(v)}" for k, v in changed.items()))
        click.echo(report(results))
        click.echo(f"\nwall time {wall:.1f} s on {jobs} worker process(es)")
