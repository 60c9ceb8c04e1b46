"""``carlatune bench loops``: tuning generic process loops, against the optimum of their
criterion, the best rule's gains and the baseline.

Each loop is the process plant (:mod:`carlatune.drivers.sim.process`) under the drive's
PID with the pid-loop template's trial and reward (IAE of a set-point step up and back,
the step's overshoot, the output's effort), its baseline a working but slow tuning:

- ``fopdt-lag``: FOPDT, K 2, T 10 s, L 1 s (lag-dominant);
- ``fopdt-delay``: FOPDT, K 1.5, T 2 s, L 5 s (delay-dominant);
- ``sopdt``: K 2, T1 5 s, T2 1 s, L 0.5 s (the templates' simulated drive);
- ``integrating``: K 0.05 /s, L 2 s (a level).

For every loop, seed and budget (20, 50, 100 trials) a dry run tunes it (measurement noise
0.05 %) and its recommended gains are scored on the model without noise
(:func:`carlatune.identify.predict.predict`, the reward of one trial): the gains the run
recommends, as its gains file would (:mod:`carlatune.recommendation`: the verified ones,
or the baseline's or start's when those measured better). The criterion is the
cost, minus the reward; each is compared, as a ratio, with

- the optimum: ``scipy.optimize.minimize`` (Nelder-Mead inside the parameter box, from the
  best rule's gains and from the baseline) of the same noise-free cost;
- the best rule: the least predicted cost of SIMC, lambda, AMIGO PI and PID on the true
  model (:mod:`carlatune.identify.rules`), clipped to the box;
- the baseline.

``--random N`` tunes a population of N loops drawn instead (:func:`random_loops`): the
search's part of a run is nearly deterministic (the seeds move only the measurement
noise), so the four loops above are about four paths of it, and a change to the search
wants many loops to be told from its luck on one.

``--start rule`` starts each run from the best rule's gains (``run --start``) instead of
the baseline, which the run measures in a start trial of its own. The tables give medians
over the seeds, and how many seeds' runs kept the start or the baseline (their search did
not beat it).
"""

from __future__ import annotations

import json
import statistics
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import click

from carlatune.bench.tables import table

BUDGETS = (20, 50, 100)
NOISE = 0.05
Loop = tuple[str, dict[str, float], dict[str, float]]
#: name -> (model, parameters, baseline gains)
LOOPS: dict[str, Loop] = {
    "fopdt-lag": ("fopdt", {"K": 2.0, "T": 10.0, "L": 1.0},
                  {"kp": 1.0, "ki": 0.1, "kd": 0.0}),
    "fopdt-delay": ("fopdt", {"K": 1.5, "T": 2.0, "L": 5.0},
                    {"kp": 0.3, "ki": 0.06, "kd": 0.0}),
    "sopdt": ("sopdt", {"K": 2.0, "T1": 5.0, "T2": 1.0, "L": 0.5},
              {"kp": 1.0, "ki": 0.1, "kd": 0.0}),
    "integrating": ("integrating", {"K": 0.05, "L": 2.0},
                    {"kp": 2.0, "ki": 0.02, "kd": 0.0}),
}


#: the population's kinds, in turn
RANDOM_KINDS = ("fopdt", "sopdt", "integrating")
#: the baseline's closed-loop time, in multiples of the lambda rule's default (the dominant
#: lag, or 3 L for an integrating process): a working loop, slower than the process
SLOW = 1.5


def random_loops(count: int, seed: int = 0) -> dict[str, Loop]:
    """``count`` loops, the kinds in turn, their parameters drawn log-uniformly where a
    set-point step of the trial (20 s up, 20 s back) can settle: FOPDT K 0.5-3, T 2-8 s,
    L 0.1-1 times T (at most 5 s); SOPDT K 0.5-3, T1 2-8 s, T2 0.1-0.5 times T1, L 0.2-2 s;
    integrating K 0.02-0.1 /s, L 0.5-2 s. The baseline is the lambda rule's PI at a
    closed-loop time :data:`SLOW` times its default; a loop whose baseline the
    pid-loop-sim box (``kp`` 0.2-5, ``ki`` 0-1) does not hold is drawn again, as its
    engineer would have given it a box that does."""
    import numpy as np

    from carlatune.identify.rules import lambda_rule

    rng = np.random.default_rng(seed)

    def logu(lo: float, hi: float) -> float:
        return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))

    out: dict[str, Loop] = {}
    while len(out) < count:
        i = len(out)
        kind = RANDOM_KINDS[i % len(RANDOM_KINDS)]
        if kind == "fopdt":
            T = logu(2.0, 8.0)
            p = {"K": logu(0.5, 3.0), "T": T, "L": min(5.0, T * logu(0.1, 1.0))}
            lam = SLOW * p["T"]
        elif kind == "sopdt":
            T1 = logu(2.0, 8.0)
            p = {"K": logu(0.5, 3.0), "T1": T1, "T2": T1 * logu(0.1, 0.5),
                 "L": logu(0.2, 2.0)}
            lam = SLOW * T1
        else:
            p = {"K": logu(0.02, 0.1), "L": logu(0.5, 2.0)}
            lam = SLOW * 3.0 * p["L"]
        gains = lambda_rule(kind, p, p["L"], lam).parallel()
        baseline = {"kp": round(gains["kp"], 4), "ki": round(gains["ki"], 4), "kd": 0.0}
        if not (0.2 <= baseline["kp"] <= 5.0 and 0.0 < baseline["ki"] <= 1.0):
            continue
        params = {k: round(v, 4) for k, v in p.items()}
        out[f"r{i}-{kind}"] = (kind, params, baseline)
    return out


def loop_profile(name: str, directory: Path, loop: Loop | None = None) -> Path:
    """The pid-loop-sim profile with the loop's process and baseline (``loop``: this one
    instead of :data:`LOOPS`'s)."""
    import yaml

    from carlatune.profile import load_profile

    kind, parameters, baseline = loop or LOOPS[name]
    data = yaml.safe_load(load_profile("pid-loop-sim").text)
    options = data["driver"]["sim"]["options"]
    for key in ("K", "T", "T1", "T2", "L"):
        options.pop(key, None)
    options.update(model=kind, **parameters, noise=NOISE, gains=dict(baseline))
    for role, value in baseline.items():
        data["parameters"][role]["baseline"] = value
    data["name"] = f"loop-{name}"
    path = directory / f"loop-{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _cost(profile: Any, model: Any, candidate: Mapping[str, float]) -> float:
    from carlatune.identify.predict import predict

    pred = predict(profile, model, candidate)
    return -pred.reward if pred.reward is not None else float("inf")


def optimum(profile: Any, model: Any, starts: Sequence[Mapping[str, float]]
            ) -> tuple[float, dict[str, float]]:
    """The least noise-free cost in the parameter box (Nelder-Mead from each start)."""
    import numpy as np
    import scipy.optimize

    names = list(profile.parameters)
    low = np.array([profile.parameters[n].low for n in names])
    high = np.array([profile.parameters[n].high for n in names])
    span = high - low

    def f(x: Any) -> float:
        z = np.clip(x, 0.0, 1.0)
        return _cost(profile, model, dict(zip(names, (low + z * span).tolist(), strict=True)))

    best_cost, best_x = float("inf"), None
    for start in starts:
        x0 = np.clip((np.array([start[n] for n in names]) - low) / span, 0.0, 1.0)
        res = scipy.optimize.minimize(f, x0, method="Nelder-Mead",
                                      bounds=[(0.0, 1.0)] * len(names),
                                      options={"maxfev": 250, "xatol": 1e-3, "fatol": 1e-3})
        if res.fun < best_cost:
            best_cost, best_x = float(res.fun), np.clip(res.x, 0.0, 1.0)
    assert best_x is not None
    return best_cost, dict(zip(names, (low + best_x * span).tolist(), strict=True))


def tuned_cost(path: Path, profile: Any, model: Any, trials: int, seed: int,
               start: str, out: Path) -> tuple[float, str]:
    """The noise-free cost of what the run recommends, and which values those are
    (tuned, start or baseline)."""
    from carlatune import session
    from carlatune.identify.predict import best_rule, rule_results

    def rule_start(p: Any) -> tuple[dict[str, float], dict[str, Any]]:
        chosen = best_rule(rule_results(p, model))
        return dict(chosen.candidate), {"rule": chosen.rule, "predicted": None,
                                        "file": "(bench)", "values": chosen.candidate}

    plan = session.plan(path, mode=session.DRY_RUN, trials=trials, seed=seed, out=out,
                        start_from=rule_start if start == "rule" else None)
    summary = session.execute(plan)
    return _cost(profile, model, summary.recommended), summary.recommends


def measure(names: Sequence[str], seeds: int, budgets: Sequence[int], start: str,
            loops: Mapping[str, Loop] | None = None) -> dict[str, Any]:
    """Every loop of ``names`` (from ``loops``, else :data:`LOOPS`): its optimum, best rule,
    baseline, and the runs' costs."""
    from carlatune.bench.quiet import quiet_runs
    from carlatune.identify.predict import best_rule, rule_results
    from carlatune.process_model import ProcessModel
    from carlatune.profile import load_profile

    specs = loops or LOOPS

    results: dict[str, Any] = {}
    with quiet_runs(), tempfile.TemporaryDirectory() as tmp:
        for name in names:
            kind, parameters, _ = specs[name]
            path = loop_profile(name, Path(tmp), specs[name])
            profile = load_profile(path)
            model = ProcessModel(kind, dict(parameters))
            rules = rule_results(profile, model)
            best = best_rule(rules)
            rule_cost = -(best.prediction.reward if best.prediction and
                          best.prediction.reward is not None else float("-inf"))
            base_cost = _cost(profile, model, profile.baseline)
            opt_cost, opt_at = optimum(profile, model, [best.candidate, profile.baseline])
            tuned: dict[int, list[float]] = {}
            kept: dict[int, list[str]] = {}
            for trials in budgets:
                runs = [tuned_cost(path, profile, model, trials, seed, start,
                                   Path(tmp) / f"{name}-{trials}-{seed}")
                        for seed in range(seeds)]
                tuned[trials] = [cost for cost, _ in runs]
                kept[trials] = [recommends for _, recommends in runs]
            results[name] = {"model": kind, "parameters": dict(parameters),
                             "optimum": opt_cost, "optimum_at": opt_at,
                             "best_rule": best.rule, "rule": rule_cost,
                             "rule_at": best.candidate, "baseline": base_cost,
                             "tuned": {str(k): v for k, v in tuned.items()},
                             "recommends": {str(k): v for k, v in kept.items()}}
    return results


def tables(results: Mapping[str, Any], budgets: Sequence[int], seeds: int, start: str
           ) -> str:
    head = ["loop", "optimum", "best rule", "rule/opt", "baseline/opt"]
    rows = [[n, r["optimum"], r["best_rule"], r["rule"] / r["optimum"],
             r["baseline"] / r["optimum"]] for n, r in results.items()]
    out = [table("the loops: least cost (scipy), the best rule's and the baseline's, "
                 "noise-free", head, rows)]
    rows = []
    for n, r in results.items():
        for trials in budgets:
            med = statistics.median(r["tuned"][str(trials)])
            kept = r["recommends"][str(trials)]
            rows.append([n, trials, med, med / r["optimum"], med / r["rule"],
                         med / r["baseline"],
                         max(r["tuned"][str(trials)]) / r["rule"],
                         f"{kept.count('start')}/{kept.count('baseline')}"])
    out.append(table(f"tuned from the {start}: median cost over {seeds} seeds, as a ratio "
                     "(1 = equal; below 1: better); kept: the seeds whose run recommends "
                     "the start / the baseline",
                     ["loop", "trials", "tuned", "/optimum", "/best rule", "/baseline",
                      "worst/best rule", "kept"], rows))
    return "\n\n".join(out)


def population_table(results: Mapping[str, Any], budgets: Sequence[int]) -> str:
    """Over the loops, each loop's median cost as a ratio to its optimum: the median and
    the worst loop, how many loops are within 5 % of their optimum and how many are
    below their best rule."""
    import numpy as np

    rows = []
    for trials in budgets:
        opt = [statistics.median(r["tuned"][str(trials)]) / r["optimum"]
               for r in results.values()]
        rule = [statistics.median(r["tuned"][str(trials)]) / r["rule"]
                for r in results.values()]
        rows.append([trials, len(opt), float(np.median(opt)),
                     float(np.percentile(opt, 90)), max(opt),
                     sum(v <= 1.05 for v in opt), sum(v < 1.0 for v in rule)])
    return table("the population: each loop's median cost over its seeds as a ratio to its "
                 "optimum", ["trials", "loops", "median", "90th pct", "worst",
                             "within 5 %", "below rule"], rows)


@click.command("loops")
@click.option("--seeds", type=click.IntRange(1), default=10, show_default=True)
@click.option("--budgets", default=",".join(map(str, BUDGETS)), show_default=True,
              help="Trial budgets, comma-separated.")
@click.option("--only", multiple=True, type=click.Choice(list(LOOPS)),
              help="Only these loops (repeatable).")
@click.option("--start", type=click.Choice(["baseline", "rule"]), default="baseline",
              show_default=True, help="Where each run's search starts.")
@click.option("--random", "population", type=click.IntRange(1), default=None,
              metavar="N", help="A population of N random loops instead of the four "
              "(FOPDT, SOPDT and integrating in turn; a summary table over them).")
@click.option("--random-seed", type=click.IntRange(0), default=0, show_default=True,
              help="The seed the population is drawn with.")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
def command(seeds: int, budgets: str, only: tuple[str, ...], start: str,
            population: int | None, random_seed: int, as_json: bool) -> None:
    """Tuning generic loops against the optimum of their criterion, the best rule and the
    baseline."""
    from carlatune.errors import UsageError

    try:
        chosen = tuple(int(b) for b in budgets.split(","))
    except ValueError:
        raise UsageError(f"--budgets: {budgets!r} is not a list of integers") from None
    if not chosen or min(chosen) < 1:
        raise UsageError(f"--budgets: {budgets!r}: each at least 1")
    if population is not None and only:
        raise UsageError("--only names one of the four loops; it does not go with --random")
    loops = random_loops(population, random_seed) if population is not None else LOOPS
    results = measure(only or tuple(loops), seeds, chosen, start, loops)
    if as_json:
        click.echo(json.dumps(results))
    else:
        click.echo(tables(results, chosen, seeds, start))
        if population is not None:
            click.echo("\n" + population_table(results, chosen))
