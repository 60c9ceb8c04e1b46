"""``carlatune bench plants``: how fast each simulated plant runs, bare and through the driver.

Each built-in plant runs with the options and the baseline values of the profile named after
it (``tractor`` for the tractor, ...; the process plant, which stands for a user's drive,
has the ``pid-loop-sim`` profile that names it as its machine), two ways:

* bare: trials back to back for ``--seconds`` of wall time, one ``plant.step`` call per
  step (start, step until ``done``, release; a plant that runs continuously, with no start
  edge, steps the profile's ``settle`` and ``duration``), giving the plant steps per second
  and the steps of one trial;
* through ``SimDriver``: ``--trials`` trials of the profile by the trial runner
  (:func:`carlatune.trial.run_trial`, which reads the signals and ``done`` after every
  step), what a dry run spends on its plant without the learner, journal or checkpoints.

Rounds alternate the plants so that load on a shared machine hits them alike; the tables
give the median of ``--rounds`` rounds.
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Sequence
from typing import Any

import click

from carlatune.bench.tables import table
from carlatune.errors import UsageError
from carlatune.names import suggest


def plant_profiles() -> dict[str, str]:
    """Built-in plant -> the built-in profile named after it, else the first built-in
    simulated profile whose machine it is (every built-in plant has one or the other)."""
    from carlatune.drivers.sim.plant import builtin_plants
    from carlatune.profile import builtin_names, load_profile

    names = builtin_names()
    out: dict[str, str] = {}
    for plant in builtin_plants():
        if plant in names:
            out[plant] = plant
            continue
        machines = [n for n in sorted(names) if (p := load_profile(n)).driver_kind == "sim"
                    and p.machine == plant]
        if machines:
            out[plant] = machines[0]
    missing = [p for p in builtin_plants() if p not in out]
    if missing:
        raise UsageError(f"no profile named after the plant(s) {', '.join(missing)} or "
                         "simulating them")
    return out


def _baseline_inputs(profile: Any, plant: Any) -> dict[str, float]:
    from carlatune.trial import written_values

    return {**plant.defaults(), **written_values(profile, profile.baseline)}


def bare_round(profile_name: str, seconds: float, seed: int) -> tuple[float, float]:
    """Plant steps per second and steps per trial, trials back to back for ``seconds``."""
    from carlatune.bench.episode import run_episode
    from carlatune.drivers.sim.plant import make_plant
    from carlatune.profile import load_profile

    profile = load_profile(profile_name)
    cfg = profile.driver_config
    plant = make_plant(str(cfg["plant"]), **dict(cfg.get("options") or {}))
    plant.reset(seed=seed)
    inputs = _baseline_inputs(profile, plant)
    continuous = "start" not in plant.inputs
    per_trial = round((profile.trial.settle + profile.trial.duration) / plant.dt)
    steps = trials = 0
    start = time.perf_counter()
    while True:
        if continuous:
            for _ in range(per_trial):
                plant.step(inputs)
            steps += per_trial
        else:
            steps += run_episode(plant, inputs)[1]
        trials += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return steps / elapsed, steps / trials


def driver_round(profile_name: str, trials: int, seed: int) -> float:
    """Wall seconds of ``trials`` trials of the profile through SimDriver and run_trial."""
    from carlatune.profile import load_profile
    from carlatune.session import DRY_RUN, build_driver
    from carlatune.trial import OK, run_trial, written_values

    profile = load_profile(profile_name)
    values = written_values(profile, profile.baseline)
    holding: dict[str, float] | None = None
    with build_driver(profile, DRY_RUN, seed) as driver:
        start = time.perf_counter()
        for _ in range(trials):
            result = run_trial(driver, profile, values, holding)
            if result.status != OK:
                raise UsageError(f"{profile_name}: a baseline trial {result.status}: "
                                 f"{result.error}")
            holding = values
        return time.perf_counter() - start


def bench(plants: Sequence[str], rounds: int, seconds: float, trials: int,
          seed: int) -> dict[str, Any]:
    profiles = plant_profiles()
    raw: dict[str, dict[str, list[float]]] = {
        p: {"steps_per_s": [], "steps_per_trial": [], "driver_s": []} for p in plants}
    for _ in range(rounds):
        for p in plants:
            rate, per_trial = bare_round(profiles[p], seconds, seed)
            raw[p]["steps_per_s"].append(rate)
            raw[p]["steps_per_trial"].append(per_trial)
            raw[p]["driver_s"].append(driver_round(profiles[p], trials, seed))
    return {"settings": {"rounds": rounds, "seconds": seconds, "trials": trials, "seed": seed},
            "plants": {p: {"profile": profiles[p],
                           **{k: statistics.median(v) for k, v in raw[p].items()},
                           "rounds": raw[p]} for p in plants}}


def render(result: dict[str, Any]) -> str:
    s = result["settings"]
    rows = [[p, r["profile"], f"{r['steps_per_s']:,.0f}".replace(",", " "),
             f"{r['steps_per_trial']:.0f}", f"{r['driver_s']:.2f}",
             f"{r['driver_s'] / s['trials'] * 1e3:.2f}"]
            for p, r in result["plants"].items()]
    head = ["plant", "profile", "steps/s (bare)", "steps per trial",
            f"{s['trials']} trials via SimDriver (s)", "ms per trial"]
    return table(f"carlatune bench plants  (settings: {json.dumps(s)}); medians of "
                 f"{s['rounds']} rounds", head, rows)


@click.command("plants", help=__doc__.split("\n\n")[0])
@click.option("--only", "only", multiple=True, metavar="PLANT",
              help="Only this built-in plant (repeatable).")
@click.option("--rounds", type=click.IntRange(1), default=5, show_default=True)
@click.option("--seconds", type=click.FloatRange(0.01), default=0.3, show_default=True,
              help="Wall time of each bare round.")
@click.option("--trials", type=click.IntRange(1), default=300, show_default=True,
              help="Trials of each round through SimDriver.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--quick", is_flag=True, help="A smoke test: 1 round of 0.05 s and 5 trials.")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
def command(only: tuple[str, ...], rounds: int, seconds: float, trials: int, seed: int,
            quick: bool, as_json: bool) -> None:
    known = list(plant_profiles())
    for name in only:
        if name not in known:
            raise UsageError(f"--only: unknown plant {name!r}{suggest(name, known)}; known: "
                             f"{', '.join(known)}")
    if quick:
        rounds, seconds, trials = 1, 0.05, 5
    result = bench(list(only) or known, rounds, seconds, trials, seed)
    click.echo(json.dumps(result, indent=1) if as_json else render(result))
