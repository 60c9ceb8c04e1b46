"""``carlatune bench learners``: the learners on the thesis's test functions, and their cost.

Sections (all seeded, all in one run):

- ``bandits``: rho1-rho6 and the drifting rho1' (Fig 6.2, 6.3): mean expected reward per
  block of trials for Howell's CARLA, +adaptive spreading rate, CARLA+ (also standardized
  rewards), CALA and HOO.
- ``games``: rho7, rho8 (Fig 6.5): the CARLA team against ESCARLA, and ESCARLA's phases
  with their excluded regions (Fig 6.6).
- ``table62``: random functions rho9-rho12 (section 6.1.2): global maximum minus the mean
  expected reward of the last tenth of the trials, for CARLA, CARLA+ and ESCARLA, with
  Wilcoxon signed-rank tests (Table 6.2).
- ``speed``: seconds per ask+tell of the closed form with k bells against Howell's grid
  reference (1000 points), as a ratio measured in the same run.
- ``memory``: state size after many tells under the memory cap, and the cap's effect on
  the policy (largest CDF difference against the uncapped closed form fed the same trials).

Rewards are scored by their noise-free expectation at the chosen action (the mean the noisy
observations scatter around), which lowers the variance of the tables, not their mean.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import click
import numpy as np
from scipy import stats

from carlatune.bench.executor import run_jobs
from carlatune.bench.grid_reference import GridCARLA
from carlatune.bench.tables import table
from carlatune.bench.testfunctions import FIXED, RANDOM_KINDS, TestFunction, random_functions
from carlatune.clitypes import SEED
from carlatune.learners import CARLA, ESCARLA, make_learner
from carlatune.learners.automaton import CARLA_OPTIONS, Automaton
from carlatune.learners.options import resolve

# Table 6.1: HOO's (rho, v1) per function; rho1' uses rho1's
HOO_PARAMS = {"rho1": (0.5359, 3.9187), "rho2": (0.2872, 1.0447), "rho3": (0.4061, 2.4623),
              "rho4": (0.5359, 3.9187), "rho5": (0.2872, 1.0447), "rho6": (0.4061, 2.4623),
              "rho1'": (0.5359, 3.9187)}

ORIGINAL: dict[str, Any] = {"adaptive_spread": False, "standardize": False}
SPREAD_ONLY: dict[str, Any] = {"standardize": False}


def methods_for(fn_name: str) -> dict[str, tuple[str, dict[str, Any]]]:
    rho, v1 = HOO_PARAMS[fn_name]
    floor: dict[str, Any] = {"spread_min": 0.02} if fn_name == "rho1'" else {}
    return {"CARLA": ("carla", {**ORIGINAL, **floor}),
            "+spread": ("carla", {**SPREAD_ONLY, **floor}),
            "CARLA+": ("carla", dict(floor)),
            "CALA": ("cala", {}),
            "HOO": ("hoo", {"rho": rho, "v1": v1})}


def episode(kind: str, options: dict[str, Any], fn: TestFunction, trials: int,
            seed: int) -> np.ndarray:
    """Expected reward of each trial's action for one seeded run."""
    names = ["u1", "u2"][:fn.dim] if fn.dim > 1 else ["u"]
    learner = make_learner(kind, {n: (0.0, 1.0) for n in names}, seed=seed, **options)
    noise = np.random.default_rng(seed + 7919)
    out = np.empty(trials)
    for k in range(trials):
        c = learner.ask()
        u: Any = [c[n] for n in names] if fn.dim > 1 else c["u"]
        learner.tell(c, fn.sample(u, noise, k))
        out[k] = float(fn.expected(u, k))
    return out


FixedJob = tuple[str, str, str, dict[str, Any], int, int]


def _fixed_job(args: FixedJob) -> tuple[str, str, list[float]]:
    fn_name, method, kind, options, trials, seed = args
    return fn_name, method, episode(kind, options, FIXED[fn_name], trials, seed).tolist()


def blocks(values: np.ndarray, count: int) -> list[float]:
    return [float(b.mean()) for b in np.array_split(values, count)]


def bench_bandits(runs: int, trials: int, seed: int, workers: int) -> dict[str, Any]:
    names = ["rho1", "rho2", "rho3", "rho4", "rho5", "rho6", "rho1'"]
    jobs = [(n, m, kind, opts, trials, seed + r) for n in names
            for m, (kind, opts) in methods_for(n).items() for r in range(runs)]
    curves: dict[str, dict[str, list[np.ndarray]]] = {}
    for n, m, values in run_jobs(_fixed_job, jobs, workers):
        curves.setdefault(n, {}).setdefault(m, []).append(np.asarray(values))
    out: dict[str, Any] = {}
    for n in names:
        out[n] = {"maximum": FIXED[n].maximum(), "methods": {}}
        for m, runs_values in curves[n].items():
            mean_curve = np.mean(runs_values, axis=0)
            out[n]["methods"][m] = {"blocks": blocks(mean_curve, 5),
                                    "overall": float(mean_curve.mean())}
    return out


# ESCARLA/5.3: ESCARLA whose CARLAs use Alg 5.3's delta as printed (mass_spread="initial")
GAME_METHODS = ("CARLA+", "ESCARLA", "ESCARLA/5.3")


def _game_job(args: tuple[str, str, int, int]) -> tuple[str, str, list[float], Any]:
    fn_name, method, trials, seed = args
    fn = FIXED[fn_name]
    if method == "CARLA+":
        return fn_name, method, episode("carla", {}, fn, trials, seed).tolist(), None
    opts: dict[str, Any] = {"max_phase_trials": trials // 5}
    if method == "ESCARLA/5.3":
        opts["mass_spread"] = "initial"
    learner = ESCARLA({"u1": (0.0, 1.0), "u2": (0.0, 1.0)}, seed=seed, **opts)
    noise = np.random.default_rng(seed + 7919)
    values = []
    for k in range(trials):
        c = learner.ask()
        u = [c["u1"], c["u2"]]
        learner.tell(c, fn.sample(u, noise, k))
        values.append(float(fn.expected(u, k)))
    phases = learner.phases()
    return fn_name, method, values, phases


def bench_games(runs: int, trials: int, seed: int, workers: int) -> dict[str, Any]:
    jobs = [(n, m, trials, seed + r) for n in ("rho7", "rho8") for m in GAME_METHODS
            for r in range(runs)]
    out: dict[str, Any] = {}
    for n, m, values, phases in run_jobs(_game_job, jobs, workers):
        entry = out.setdefault(n, {"maximum": FIXED[n].maximum(), "methods": {}})
        acc = entry["methods"].setdefault(m, {"curves": [], "phases": None})
        acc["curves"].append(np.asarray(values))
        if phases is not None and acc["phases"] is None:
            acc["phases"] = phases  # the first seed's phases, for the Fig 6.6 picture
    for entry in out.values():
        for acc in entry["methods"].values():
            mean_curve = np.mean(acc.pop("curves"), axis=0)
            acc["blocks"] = blocks(mean_curve, 5)
            acc["overall"] = float(mean_curve.mean())
    return out


def _table_job(args: tuple[str, int, int, str, int, int]) -> tuple[str, int, str, float,
                                                                  float]:
    kind, count, index, method, trials, seed = args
    fn = random_functions(kind, count, seed)[index]
    opts: dict[str, Any]
    if method == "CARLA":
        lk, opts = "carla", dict(ORIGINAL)
    elif method == "CARLA+":
        lk, opts = "carla", {}
    else:
        lk, opts = "escarla", {"max_phase_trials": trials // 5}
    values = episode(lk, opts, fn, trials, seed + 1000 * index)
    tail = values[-max(1, trials // 10):]
    best = fn.maximum()
    return kind, index, method, float(best - tail.mean()), float(best - values.mean())


def bench_table62(count: int, trials: int, seed: int, workers: int) -> dict[str, Any]:
    methods = ("CARLA", "CARLA+", "ESCARLA")
    jobs = [(k, count, i, m, trials, seed) for k in RANDOM_KINDS for i in range(count)
            for m in methods]
    gaps: dict[str, dict[str, list[float]]] = {k: {m: [0.0] * count for m in methods}
                                              for k in RANDOM_KINDS}
    whole: dict[str, dict[str, list[float]]] = {k: {m: [0.0] * count for m in methods}
                                               for k in RANDOM_KINDS}
    for kind, index, method, gap, gap_all in run_jobs(_table_job, jobs, workers):
        gaps[kind][method][index] = gap
        whole[kind][method][index] = gap_all
    out: dict[str, Any] = {}
    for k in RANDOM_KINDS:
        g = gaps[k]
        out[k] = {m: float(np.mean(g[m])) for m in methods}
        out[k]["p CARLA vs CARLA+"] = _wilcoxon(g["CARLA"], g["CARLA+"])
        out[k]["p CARLA+ vs ESCARLA"] = _wilcoxon(g["CARLA+"], g["ESCARLA"])
        # the same gap against the mean over all the trials, learning included
        out[k]["all trials"] = {m: float(np.mean(whole[k][m])) for m in methods}
    return out


def _wilcoxon(a: Sequence[float], b: Sequence[float]) -> float | None:
    diff = np.asarray(a) - np.asarray(b)
    if len(diff) < 2 or np.all(diff == 0):
        return None
    return float(stats.wilcoxon(a, b).pvalue)


def _time_steps(step: Callable[[], None], n: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            step()
        times.append((time.perf_counter() - t0) / n)
    return float(np.median(times))


def _reward(u: float) -> float:
    return math.exp(-0.5 * (u - 0.5) ** 2 / 0.04)  # rho1, inline: cheap beside the learner


def bench_speed(sizes: Sequence[int], steps: int, repeats: int, seed: int) -> dict[str, Any]:
    opts = resolve("carla", CARLA_OPTIONS, {**ORIGINAL, "max_bells": None})
    rng = np.random.default_rng(seed)
    grid = GridCARLA(points=1000)

    def grid_step() -> None:
        u = grid.sample(rng)
        grid.update(u, _reward(u), 0.1, 0.2)

    grid_cost = _time_steps(grid_step, steps, repeats)
    rows = []
    for k in sizes:
        a = Automaton(opts)
        while a.mix.added < k:  # grow the policy to k bells through real tells
            u = a.sample(rng)
            a.update(u, _reward(u))

        def mix_step(a: Automaton = a) -> None:
            u = a.sample(rng)
            a.update(u, _reward(u))

        cost = _time_steps(mix_step, steps, repeats)
        rows.append({"k": k, "mixture_s": cost, "grid_s": grid_cost, "ratio": grid_cost / cost})
    return {"grid_points": 1000, "rows": rows}


def bench_memory(tells: int, accuracy_tells: int, seed: int) -> dict[str, Any]:
    cap = CARLA_OPTIONS["max_bells"].default
    learner = CARLA({"u": (0.0, 1.0)}, seed=seed)
    t0 = time.perf_counter()
    for _ in range(tells):
        c = learner.ask()
        learner.tell(c, _reward(c["u"]))
    elapsed = time.perf_counter() - t0
    size = len(json.dumps(learner.state_dict()))
    agent = learner.agents[0]
    # the cap's effect: the same trials fed to a capped and an uncapped policy
    capped = Automaton(resolve("carla", CARLA_OPTIONS, {}))
    exact = Automaton(resolve("carla", CARLA_OPTIONS, {"max_bells": None}))
    rng = np.random.default_rng(seed)
    for _ in range(accuracy_tells):
        u = capped.sample(rng)
        r = _reward(u)
        capped.update(u, r)
        exact.update(u, r)
    x = np.linspace(0.0, 1.0, 2001)
    sup = float(np.max(np.abs(capped.mix.cdf(x) - exact.mix.cdf(x))))
    return {"cap": cap, "tells": tells, "seconds": elapsed, "stored_bells": len(agent.mix.centre),
            "folded_bells": agent.mix.folded, "state_json_bytes": size,
            "accuracy_tells": accuracy_tells, "cdf_sup_difference": sup,
            "uncapped_bells": exact.mix.added}


def render(results: dict[str, Any]) -> str:
    out = [f"carlatune bench learners  (settings: {json.dumps(results['settings'])})"]
    if "bandits" in results:
        rows = []
        for fn, entry in results["bandits"].items():
            for m, v in entry["methods"].items():
                rows.append([fn, m, *v["blocks"], v["overall"], entry["maximum"]])
        out.append(table("\nBandits (Fig 6.2, 6.3): mean expected reward per fifth of the run",
                         ["fn", "method", "1/5", "2/5", "3/5", "4/5", "5/5", "all", "max"],
                         rows))
    if "games" in results:
        rows = []
        for fn, entry in results["games"].items():
            for m, v in entry["methods"].items():
                rows.append([fn, m, *v["blocks"], v["overall"], entry["maximum"]])
        out.append(table("\nGames (Fig 6.5): mean expected reward per fifth of the run",
                         ["fn", "method", "1/5", "2/5", "3/5", "4/5", "5/5", "all", "max"],
                         rows))
        rows = []
        for fn, entry in results["games"].items():
            for m, acc in entry["methods"].items():
                for p in acc["phases"] or []:
                    act = ", ".join(f"{v:.2f}" for v in p["action"].values())
                    cut = "; ".join("-" if iv is None else f"[{iv[0]:.2f}, {iv[1]:.2f}]"
                                    for iv in p["excluded"].values())
                    rows.append([fn, m, p["phase"], p["trials"], str(p["converged"]),
                                 f"({act})", p["average_reward"], cut,
                                 "*" if p["best"] else ""])
        out.append(table("\nESCARLA phases, first seed (Fig 6.6)",
                         ["fn", "method", "phase", "trials", "conv", "action", "avg reward",
                          "excluded (u1; u2)", "best"], rows))
    if "table62" in results:
        rows = [[k, v["CARLA"], v["CARLA+"], v["ESCARLA"], v["p CARLA vs CARLA+"],
                 v["p CARLA+ vs ESCARLA"], v["all trials"]["CARLA"],
                 v["all trials"]["CARLA+"], v["all trials"]["ESCARLA"]]
                for k, v in results["table62"].items()]
        out.append(table("\nTable 6.2: global maximum - mean expected reward of the last tenth "
                         "of the trials (lower is better); Wilcoxon signed-rank p; the same "
                         "gap over all trials",
                         ["fn", "CARLA", "CARLA+", "ESCARLA", "p C vs C+", "p C+ vs ES",
                          "all: CARLA", "all: CARLA+", "all: ESCARLA"], rows))
    if "speed" in results:
        rows = [[r["k"], r["mixture_s"] * 1e6, r["grid_s"] * 1e6, r["ratio"]]
                for r in results["speed"]["rows"]]
        out.append(table("\nCost per ask+tell (median), closed form vs grid of 1000 points",
                         ["k bells", "closed us", "grid us", "grid/closed"], rows))
    if "memory" in results:
        m = results["memory"]
        rows = [[m["tells"], m["cap"], m["stored_bells"], m["folded_bells"],
                 m["state_json_bytes"], m["seconds"], m["accuracy_tells"],
                 m["cdf_sup_difference"]]]
        out.append(table("\nMemory cap", ["tells", "cap", "stored", "folded", "state bytes",
                                          "seconds", "tells (acc.)", "sup|F cap - F|"], rows))
    return "\n".join(out)


SECTIONS = ("bandits", "games", "table62", "speed", "memory")


@click.command("learners")
@click.option("--quick", is_flag=True, help="Small sizes (about a minute).")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--runs", type=click.IntRange(1), default=None,
              help="Seeds per curve (bandits, games).")
@click.option("--trials", type=click.IntRange(50), default=None, help="Trials per run.")
@click.option("--functions", type=click.IntRange(2), default=None,
              help="Random functions per kind (Table 6.2).")
@click.option("--only", type=click.Choice(SECTIONS), multiple=True,
              help="Run only these sections (repeatable).")
@click.option("--jobs", type=click.IntRange(1), default=2, show_default=True,
              help="Worker processes.")
def command(quick: bool, as_json: bool, seed: int, runs: int | None, trials: int | None,
            functions: int | None, only: tuple[str, ...], jobs: int) -> None:
    """CARLA variants, ESCARLA and baselines on the thesis test functions; speed and memory."""
    settings: dict[str, Any] = {"seed": seed, "runs": runs or (2 if quick else 10),
                "trials": trials or (1500 if quick else 4000),
                "game_trials": trials or (2500 if quick else 10000),
                "functions": functions or (4 if quick else 50),
                "table_trials": trials or (2000 if quick else 10000),
                "speed_sizes": [1000, 10000] if quick else [1000, 10000, 100000],
                "memory_tells": 20000 if quick else 1000000,
                "accuracy_tells": 20000 if quick else 100000, "jobs": jobs}
    chosen = only or SECTIONS
    results: dict[str, Any] = {"settings": settings}
    if "bandits" in chosen:
        results["bandits"] = bench_bandits(settings["runs"], settings["trials"], seed, jobs)
    if "games" in chosen:
        results["games"] = bench_games(max(1, settings["runs"] // 2), settings["game_trials"],
                                       seed, jobs)
    if "table62" in chosen:
        results["table62"] = bench_table62(settings["functions"], settings["table_trials"],
                                           seed, jobs)
    if "speed" in chosen:
        results["speed"] = bench_speed(settings["speed_sizes"], 300 if quick else 1000,
                                       5, seed)
    if "memory" in chosen:
        results["memory"] = bench_memory(settings["memory_tells"], settings["accuracy_tells"],
                                         seed)
    click.echo(json.dumps(results, indent=1) if as_json else render(results))
