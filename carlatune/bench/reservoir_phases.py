"""Where the reservoirs profile's ESCARLA phases end, over seeds, in a direct ask/tell loop.

``python -m carlatune.bench.reservoir_phases [--seeds 20] [--trials N] [--json]``

The loop runs the profile's plant (with its options) and learner (with its options and trial
budget), one episode per trial, and scores each run as ``carlatune bench machines`` does
(:func:`carlatune.bench.machines.corner`), stopping where the profile's ``stop`` does. It
leaves out the tuner, whose per-trial records (the journal's fsync, the signals, the
policy lines) make a run last about 20 s rather than 2 s; the learner sees the same rewards
either way, but the plant's seed is the run's seed here, not the dry run's, so single runs
differ.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Sequence
from typing import Any

import click
import numpy as np

from carlatune.bench.episode import run_episode
from carlatune.bench.executor import run_jobs
from carlatune.bench.machines import CORNER_TOLERANCE, EQUILIBRIA, corner
from carlatune.drivers.sim.plant import make_plant
from carlatune.learners import make_learner
from carlatune.profile import load_profile

PROFILE = "reservoirs"


def run(seed: int, trials: int | None = None) -> list[dict[str, Any]]:
    """One run of the profile; per phase: trials, converged, where, targets, mean cost."""
    prof = load_profile(PROFILE)
    cfg = prof.driver_config
    plant = make_plant(str(cfg["plant"]), **dict(cfg.get("options") or {}))
    plant.reset(seed=seed)
    budget = trials if trials is not None else prof.stop.trials
    assert budget is not None
    bounds = {n: (p.low, p.high) for n, p in prof.parameters.items()}
    hints = {"trials": budget, "baseline": {n: p.baseline for n, p in prof.parameters.items()}}
    learner = make_learner(prof.learner.type, bounds, seed=seed, hints=hints,
                           **dict(prof.learner.options))
    until = prof.stop.convergence
    for _ in range(budget):
        if until is not None and learner.convergence() >= until:
            break
        candidate = learner.ask()
        out, _ = run_episode(plant, candidate)
        learner.tell(candidate, -out["cost"])
    phases = getattr(learner, "phases", None)
    records = phases() if callable(phases) else []
    return [{"phase": p["phase"], "trials": p["trials"], "converged": p["converged"],
             "where": corner(p["action"]), "target1": p["action"]["target1"],
             "target2": p["action"]["target2"], "mean cost": -p["average_reward"]}
            for p in records]


def summary(runs: Sequence[Sequence[dict[str, Any]]]) -> dict[str, Any]:
    """Counts per phase and per pair of phases, over runs."""
    out: dict[str, Any] = {"runs": len(runs)}
    for k in (0, 1):
        ph = [r[k] for r in runs if len(r) > k]
        costs = [p["mean cost"] for p in ph]
        out[f"phase {k + 1}"] = {
            "where": dict(sorted(Counter(p["where"] for p in ph).items())),
            "converged": sum(bool(p["converged"]) for p in ph),
            "trials, median": float(np.median([p["trials"] for p in ph])) if ph else None,
            "mean cost, median": float(np.median(costs)) if ph else None,
            "mean cost, q1-q3": [float(np.percentile(costs, 25)),
                                 float(np.percentile(costs, 75))] if ph else None}
    out["one equilibrium per phase"] = sum(
        1 for r in runs if sorted(p["where"] for p in r[:2]) == sorted(EQUILIBRIA))
    out["pairs"] = dict(Counter(" then ".join(p["where"] for p in r[:2]) for r in runs)
                        .most_common())
    return out


def _job(args: tuple[int, int | None]) -> list[dict[str, Any]]:
    return run(*args)


@click.command()
@click.option("--seeds", type=click.IntRange(1), default=20, show_default=True)
@click.option("--trials", type=click.IntRange(1), default=None,
              help="Trials per run (default: the profile's).")
@click.option("--jobs", type=click.IntRange(1), default=2, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Every run's phases too, as JSON.")
def main(seeds: int, trials: int | None, jobs: int, as_json: bool) -> None:
    args = [(s, trials) for s in range(seeds)]
    runs = run_jobs(_job, args, jobs)
    result = summary(runs)
    if as_json:
        click.echo(json.dumps({**result, "per run": runs}, indent=1))
        return
    click.echo(f"{PROFILE}: {seeds} seeds, a corner: both targets within {CORNER_TOLERANCE} "
               "of it")
    for k in (1, 2):
        s = result[f"phase {k}"]
        if s["mean cost, median"] is None:
            click.echo(f"phase {k}: no run ended it")
            continue
        q1, q3 = s["mean cost, q1-q3"]
        click.echo(f"phase {k}: {s['where']}; converged {s['converged']}; trials median "
                   f"{s['trials, median']:.0f}; mean cost median {s['mean cost, median']:.1f} "
                   f"(q1-q3 {q1:.1f}-{q3:.1f})")
    click.echo(f"one equilibrium per phase: {result['one equilibrium per phase']} of {seeds}")
    for pair, n in result["pairs"].items():
        click.echo(f"  {pair}: {n}")


if __name__ == "__main__":
    main()
