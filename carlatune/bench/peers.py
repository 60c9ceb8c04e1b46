"""``carlatune bench peers``: the project's learners against Optuna and pycma, same problems.

Problems: the thesis's rho1-rho8, ``--functions`` random functions of each of rho9-rho12
(seeded), and a dry run of every built-in profile whose machine has a simulated plant.
Methods: the default learner (``carla-budget``) and its ablations (one idea switched off
each), the thesis's CARLA+ and, on problems with several parameters, ESCARLA (its phases
from the budget hint), against Optuna's TPE and CMA-ES samplers and pycma's CMA-ES
(optional: ``pip install 'carlatune[peers]'``). Every method sees the same problems with
the same seeds (learner seed, noise stream, plant seed) in one run.

Scoring. Rewards are normalized to [0, 1] per problem: ``(r - lo) / (hi - lo)``. For a
test function ``lo``/``hi`` are the minimum and maximum of its noise-free expectation over
the domain (a dense grid), and every trial is scored by that expectation at its action
(noise moves what the learner is told, not the score). For a machine, ``hi``/``lo`` are
the largest and smallest reward measured by any method, any seed, or a scan of the range
(a grid, for up to two parameters), and a trial is scored by its measured reward. Regret of
a trial is ``1 - normalized reward``; per budget B a method gets the cumulative regret of
its first B trials and the final regret of its recommendation after B trials (a noise-free
expectation, or one more dry-run trial at the recommended values). The project's learners
are run once per budget (their schedule depends on it); the peers, whose behaviour does
not depend on the budget, run once for the largest budget and are read at each budget.

Peers. TPE: ``TPESampler(seed)``; Optuna CMA-ES: ``CmaEsSampler(seed, x0)``; pycma:
``CMAEvolutionStrategy(x0, 0.25, bounds [0, 1])`` asked and told one solution at a time,
recommending its ``xfavorite``; the Optuna samplers recommend their best trial. With a
baseline (machines) every method starts from it: the learners' warm start, CMA-ES's x0, a
first TPE trial enqueued at it; without one (test functions) the CMA-ES start at the
centre. Neither CMA-ES runs in one dimension (pycma refuses it; Optuna's sampler falls
back to random sampling), so 1-D problems get a second, ignored coordinate for them.
"""

from __future__ import annotations

import importlib.util
import json
import logging
import math
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import click
import numpy as np

from carlatune.bench.learners import run_jobs, table
from carlatune.errors import UsageError
from carlatune.learners import make_learner
from carlatune.testfunctions import FIXED, RANDOM_KINDS, TestFunction, random_functions

BUDGETS = (50, 100, 300)
PEERS = ("TPE", "optuna-CMA", "pycma")
#: the project's learners: label -> (kind, options); ablations switch off one idea each
OURS: dict[str, tuple[str, dict[str, Any]]] = {
    "default": ("carla-budget", {}),
    "-warm": ("carla-budget", {"warm_start": False}),
    "-penalty": ("carla-budget", {"penalty": False}),
    "-schedule": ("carla-budget", {"schedule": False}),
    "mean-rec": ("carla-budget", {"recommend": "mean"}),
    "CARLA+": ("carla", {}),
    "ESCARLA": ("escarla", {}),
}
#: problem groups, as the issue names them
GROUPS = {"rho1": "smooth", "rho2": "smooth", "rho3": "smooth", "rho4": "noisy",
          "rho5": "noisy", "rho6": "noisy", "rho7": "game", "rho8": "game", "rho9": "smooth",
          "rho10": "noisy", "rho11": "noisy", "rho12": "game"}

MISSING = ("the peers need optuna, cmaes and cma: pip install 'carlatune[peers]' "
           "(or run with --skip-missing)")


def peers_available() -> dict[str, bool]:
    have = {m: importlib.util.find_spec(m) is not None for m in ("optuna", "cmaes", "cma")}
    return {"TPE": have["optuna"], "optuna-CMA": have["optuna"] and have["cmaes"],
            "pycma": have["cma"]}


# -- problems ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class ProblemRef:
    """Enough to rebuild a problem in a worker process."""

    family: str          # "fixed", "random" or "machine"
    name: str            # rho1..., rho9..., or a profile name
    index: int = 0
    count: int = 0
    seed: int = 0

    @property
    def label(self) -> str:
        return f"{self.name}#{self.index}" if self.family == "random" else self.name

    @property
    def group(self) -> str:
        return "machine" if self.family == "machine" else GROUPS[self.name]


class Evaluator:
    """One problem for one seed: bounds, baseline, and a reward for a candidate."""

    bounds: dict[str, tuple[float, float]]
    baseline: dict[str, float] | None

    def observe(self, cand: Mapping[str, float], k: int) -> tuple[float, float]:
        """(reward told to the method, score of the trial)."""
        raise NotImplementedError

    def score(self, cand: Mapping[str, float]) -> float:
        """Score of a recommendation."""
        raise NotImplementedError

    def close(self) -> None:
        return None


class FunctionEvaluator(Evaluator):
    def __init__(self, fn: TestFunction, seed: int) -> None:
        self.fn = fn
        self.names = ["u"] if fn.dim == 1 else ["u1", "u2"]
        self.bounds = {n: (0.0, 1.0) for n in self.names}
        self.baseline = None
        self.noise = np.random.default_rng(seed + 7919)

    def _u(self, cand: Mapping[str, float]) -> Any:
        return cand["u"] if self.fn.dim == 1 else [cand[n] for n in self.names]

    def observe(self, cand: Mapping[str, float], k: int) -> tuple[float, float]:
        u = self._u(cand)
        return self.fn.sample(u, self.noise, k), float(self.fn.expected(u, k))

    def score(self, cand: Mapping[str, float]) -> float:
        return float(self.fn.expected(self._u(cand), 0))


class MachineEvaluator(Evaluator):
    """A dry run's trials outside the tuner: the same driver, trial and score."""

    def __init__(self, profile_name: str, seed: int) -> None:
        from carlatune.profile import load_profile
        from carlatune.session import DRY_RUN, build_driver

        self.profile = load_profile(profile_name)
        self.bounds = dict(self.profile.bounds)
        self.baseline = dict(self.profile.baseline)
        self.driver = build_driver(self.profile, DRY_RUN, seed)
        self.driver.open()
        self.holding: dict[str, float] | None = None
        self.measured: list[float] = []

    def _trial(self, cand: Mapping[str, float]) -> float:
        from carlatune.trial import OK, run_trial, written_values

        values = written_values(self.profile, cand)
        result = run_trial(self.driver, self.profile, values, self.holding)
        self.holding = values
        if result.status == OK and result.reward is not None:
            self.measured.append(result.reward)
            return float(result.reward)
        # the tuner's rule for a failed trial: the profile's penalty or the worst seen
        if self.profile.reward.failed is not None:
            return float(self.profile.reward.failed)
        return min(self.measured) if self.measured else 0.0

    def observe(self, cand: Mapping[str, float], k: int) -> tuple[float, float]:
        r = self._trial(cand)
        return r, r

    def score(self, cand: Mapping[str, float]) -> float:
        return self._trial(cand)

    def close(self) -> None:
        self.driver.close()


def evaluator(ref: ProblemRef, seed: int) -> Evaluator:
    if ref.family == "fixed":
        return FunctionEvaluator(FIXED[ref.name], seed)
    if ref.family == "random":
        return FunctionEvaluator(random_functions(ref.name, ref.count, ref.seed)[ref.index],
                                 seed + 1000 * ref.index)
    return MachineEvaluator(ref.name, seed)


def function_range(ref: ProblemRef) -> tuple[float, float]:
    """(lo, hi) of a test function's expectation over its domain."""
    fn = (FIXED[ref.name] if ref.family == "fixed"
          else random_functions(ref.name, ref.count, ref.seed)[ref.index])
    if fn.dim == 1:
        vals = fn.expected(np.linspace(0.0, 1.0, 4001), 0)
    else:
        g = np.linspace(0.0, 1.0, 301)
        g1, g2 = np.meshgrid(g, g, indexing="ij")
        vals = fn.expected(np.stack([g1.ravel(), g2.ravel()], axis=-1), 0)
    return float(np.min(vals)), max(float(np.max(vals)), fn.maximum())


def machine_scan(name: str, seed: int, points: int) -> list[float]:
    """Rewards over a grid of the range (one or two parameters), for the normalization."""
    ev = MachineEvaluator(name, seed)
    try:
        names = list(ev.bounds)
        if len(names) > 2:
            return []
        n = points if len(names) == 1 else max(3, int(math.sqrt(points)))
        axes = [np.linspace(lo, hi, n) for lo, hi in ev.bounds.values()]
        grid = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=-1)
        return [ev.score(dict(zip(names, map(float, row), strict=True))) for row in grid]
    finally:
        ev.close()


# -- methods ----------------------------------------------------------------------------------

Trace = dict[str, Any]   # {"scores": [...], "recommended": {budget: score}}


def run_ours(label: str, ref: ProblemRef, seed: int, budget: int) -> Trace:
    kind, options = OURS[label]
    ev = evaluator(ref, seed)
    try:
        hints = {"trials": budget, "baseline": ev.baseline}
        learner = make_learner(kind, ev.bounds, seed=seed, hints=hints, **options)
        scores = []
        for k in range(budget):
            cand = learner.ask()
            told, scored = ev.observe(cand, k)
            learner.tell(cand, told)
            scores.append(scored)
        return {"scores": scores, "recommended": {budget: ev.score(learner.recommend())}}
    finally:
        ev.close()


class Peer:
    """ask/tell over unit coordinates (padded to two for the CMA-ES in one dimension)."""

    def ask(self) -> list[float]:
        raise NotImplementedError

    def tell(self, x: list[float], reward: float) -> None:
        raise NotImplementedError

    def recommend(self) -> list[float]:
        raise NotImplementedError


class OptunaPeer(Peer):
    def __init__(self, sampler: str, dim: int, seed: int, x0: list[float] | None) -> None:
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.dim = dim
        self.names = [f"x{i}" for i in range(dim)]
        if sampler == "TPE":
            s: Any = optuna.samplers.TPESampler(seed=seed)
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                start = None if x0 is None else dict(zip(self.names, x0, strict=True))
                s = optuna.samplers.CmaEsSampler(seed=seed, x0=start, sigma0=0.25)
        self.study = optuna.create_study(direction="maximize", sampler=s)
        if x0 is not None and sampler == "TPE":
            self.study.enqueue_trial(dict(zip(self.names, x0, strict=True)))
        self.trial: Any = None

    def ask(self) -> list[float]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.trial = self.study.ask()
            return [self.trial.suggest_float(n, 0.0, 1.0) for n in self.names]

    def tell(self, x: list[float], reward: float) -> None:
        self.study.tell(self.trial, reward)

    def recommend(self) -> list[float]:
        best = self.study.best_trial.params
        return [float(best[n]) for n in self.names]


class PycmaPeer(Peer):
    def __init__(self, dim: int, seed: int, x0: list[float] | None) -> None:
        import cma

        start = x0 if x0 is not None else [0.5] * dim
        self.es = cma.CMAEvolutionStrategy(start, 0.25, {"bounds": [0.0, 1.0],
                                                         "seed": seed + 1, "verbose": -9})
        self.queue: list[np.ndarray] = []
        self.told: list[tuple[np.ndarray, float]] = []

    def ask(self) -> list[float]:
        if not self.queue:
            self.queue = list(self.es.ask())
        return [float(v) for v in self.queue.pop(0)]

    def tell(self, x: list[float], reward: float) -> None:
        self.told.append((np.asarray(x), -reward))  # pycma minimizes
        if not self.queue:
            xs, fs = zip(*self.told, strict=True)
            self.es.tell(list(xs), list(fs))
            self.told = []

    def recommend(self) -> list[float]:
        return [float(v) for v in np.clip(self.es.result.xfavorite, 0.0, 1.0)]


def run_peer(label: str, ref: ProblemRef, seed: int, budgets: Sequence[int]) -> Trace:
    ev = evaluator(ref, seed)
    try:
        names = list(ev.bounds)
        lows = np.array([ev.bounds[n][0] for n in names])
        spans = np.array([ev.bounds[n][1] - ev.bounds[n][0] for n in names])
        x0 = None if ev.baseline is None else \
            [float((ev.baseline[n] - lows[i]) / spans[i]) for i, n in enumerate(names)]
        pad = 1 if len(names) == 1 and label != "TPE" else 0
        if pad and x0 is not None:
            x0 = [*x0, 0.5]
        dim = len(names) + pad
        peer: Peer = PycmaPeer(dim, seed, x0) if label == "pycma" else \
            OptunaPeer(label, dim, seed, x0)

        def cand(x: list[float]) -> dict[str, float]:
            return {n: float(lows[i] + spans[i] * min(1.0, max(0.0, x[i])))
                    for i, n in enumerate(names)}

        scores, recommended = [], {}
        for k in range(max(budgets)):
            x = peer.ask()
            told, scored = ev.observe(cand(x), k)
            peer.tell(x, told)
            scores.append(scored)
            if k + 1 in budgets:
                recommended[k + 1] = ev.score(cand(peer.recommend()))
        return {"scores": scores, "recommended": recommended}
    finally:
        ev.close()


Job = tuple[str, ProblemRef, int, tuple[int, ...]]


def _job(job: Job) -> tuple[str, str, int, tuple[int, ...], Trace]:
    label, ref, seed, budgets = job
    trace = run_peer(label, ref, seed, budgets) if label in PEERS else \
        run_ours(label, ref, seed, budgets[0])
    return label, ref.label, seed, budgets, trace


# -- the run ----------------------------------------------------------------------------------

def problems(functions: int, seed: int, machines: Sequence[str]) -> list[ProblemRef]:
    out = [ProblemRef("fixed", n) for n in ("rho1", "rho2", "rho3", "rho4", "rho5", "rho6",
                                            "rho7", "rho8")]
    out += [ProblemRef("random", k, i, functions, seed) for k in RANDOM_KINDS
            for i in range(functions)]
    out += [ProblemRef("machine", m) for m in machines]
    return out


def simulated_profiles() -> list[str]:
    """Built-in profiles that a dry run can drive."""
    from carlatune.profile import builtin_names, load_profile

    out = []
    for name in builtin_names():
        p = load_profile(name)
        # a field-bus twin (<machine>-modbus) is the same problem as its sim profile
        if p.driver_kind == "sim":
            out.append(name)
    return out


def methods_for(ref: ProblemRef, dim: int, ours: Sequence[str],
                peers: Sequence[str]) -> list[str]:
    return [m for m in ours if m != "ESCARLA" or dim > 1] + list(peers)


def dim_of(ref: ProblemRef) -> int:
    if ref.family == "fixed":
        return FIXED[ref.name].dim
    if ref.family == "random":
        return 2 if ref.name == "rho12" else 1
    from carlatune.profile import load_profile

    return len(load_profile(ref.name).bounds)


def bench(seeds: int, functions: int, budgets: Sequence[int], seed: int, workers: int,
          machines: Sequence[str], ours: Sequence[str], peers: Sequence[str],
          scan: int) -> dict[str, Any]:
    refs = problems(functions, seed, machines)
    jobs: list[Job] = []
    for ref in refs:
        for label in methods_for(ref, dim_of(ref), ours, peers):
            for s in range(seed, seed + seeds):
                if label in PEERS:
                    jobs.append((label, ref, s, tuple(budgets)))
                else:
                    jobs.extend((label, ref, s, (b,)) for b in budgets)
    # longest first, so that two workers finish together
    jobs.sort(key=lambda j: -(max(j[3]) * (3 if j[1].family == "machine" else 1)
                              * (4 if j[0] == "TPE" else 1)))
    results = run_jobs(_job, jobs, workers)
    ranges: dict[str, tuple[float, float]] = {}
    for ref in refs:
        if ref.family == "machine":
            seen = [v for s in range(seed, seed + seeds) for v in machine_scan(ref.name, s, scan)]
            for _label, name, _, _, tr in results:
                if name == ref.label:
                    seen += tr["scores"] + list(tr["recommended"].values())
            ranges[ref.label] = (min(seen), max(seen))
        else:
            ranges[ref.label] = function_range(ref)
    return summarize(refs, results, ranges, budgets, ours, peers)


def summarize(refs: Sequence[ProblemRef], results: Sequence[Any],
              ranges: Mapping[str, tuple[float, float]], budgets: Sequence[int],
              ours: Sequence[str], peers: Sequence[str]) -> dict[str, Any]:
    """Per problem (random ones pooled per kind), method and budget: mean cumulative
    regret, mean final regret, and the ratio of the cumulative regret to the best peer's."""
    acc: dict[tuple[str, str, int], dict[str, list[float]]] = {}
    pool = {ref.label: (ref.name if ref.family == "random" else ref.label) for ref in refs}
    group = {pool[ref.label]: ref.group for ref in refs}
    for label, name, _, bset, tr in results:
        lo, hi = ranges[name]
        span = hi - lo if hi > lo else 1.0
        regret = [min(1.0, max(0.0, (hi - v) / span)) for v in tr["scores"]]
        for b in bset:
            key = (pool[name], label, b)
            a = acc.setdefault(key, {"cum": [], "final": []})
            a["cum"].append(float(np.sum(regret[:b])))
            a["final"].append(min(1.0, max(0.0, (hi - tr["recommended"][b]) / span)))
    out: dict[str, Any] = {}
    for (prob, label, b), a in acc.items():
        entry = out.setdefault(prob, {"group": group[prob], "budgets": {}})
        entry["budgets"].setdefault(str(b), {})[label] = {
            "cumulative": float(np.mean(a["cum"])), "final": float(np.mean(a["final"])),
            "runs": len(a["cum"])}
    for entry in out.values():
        for rows in entry["budgets"].values():
            best = [rows[p]["cumulative"] for p in peers if p in rows]
            bestf = [rows[p]["final"] for p in peers if p in rows]
            for row in rows.values():
                row["ratio"] = row["cumulative"] / min(best) if best and min(best) > 0 \
                    else None
                row["best_peer_final"] = min(bestf) if bestf else None
    return out


def render(results: Mapping[str, Any], budgets: Sequence[int], settings: Mapping[str, Any]) -> str:
    lines = [f"carlatune bench peers  (settings: {json.dumps(settings)})", ""]
    methods: list[str] = []
    for entry in results.values():
        for rows in entry["budgets"].values():
            methods += [m for m in rows if m not in methods]
    for b in budgets:
        title = (f"Budget {b}: mean cumulative regret (ratio to the best peer) / "
                 "final regret of the recommendation")
        head = ["problem", "group", *methods]
        body = []
        for prob, entry in results.items():
            rows = entry["budgets"].get(str(b), {})
            cells = [prob, entry["group"]]
            for m in methods:
                r = rows.get(m)
                if r is None:
                    cells.append("-")
                    continue
                ratio = "" if r["ratio"] is None else f" ({r['ratio']:.2f})"
                cells.append(f"{r['cumulative']:.2f}{ratio} / {r['final']:.3f}")
            body.append(cells)
        lines.append(table(title, head, body))
        lines.append("")
    return "\n".join(lines)


@click.command("peers")
@click.option("--seeds", type=click.IntRange(1), default=10, show_default=True,
              help="Seeds per problem and method.")
@click.option("--functions", type=click.IntRange(1), default=10, show_default=True,
              help="Random functions per kind (rho9-rho12).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--budgets", default=",".join(map(str, BUDGETS)), show_default=True,
              help="Trial budgets, comma-separated.")
@click.option("--jobs", type=click.IntRange(1), default=2, show_default=True,
              help="Worker processes.")
@click.option("--machines/--no-machines", default=True, show_default=True,
              help="Also the dry runs of the built-in profiles.")
@click.option("--ablations/--no-ablations", default=True, show_default=True,
              help="Also the default learner with one idea switched off.")
@click.option("--skip-missing", is_flag=True,
              help="Leave out the peers whose library is not installed (with a note).")
@click.option("--quick", is_flag=True, help="A smoke test: 1 seed, 1 function per kind, "
              "budgets 20 and 40, no ablations, machines without the scan.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of tables.")
def command(seeds: int, functions: int, seed: int, budgets: str, jobs: int, machines: bool,
            ablations: bool, skip_missing: bool, quick: bool, as_json: bool) -> None:
    """The default learner, CARLA+ and ESCARLA against Optuna (TPE, CMA-ES) and pycma."""
    try:
        bset = tuple(sorted({int(b) for b in budgets.split(",") if b.strip()}))
    except ValueError:
        raise UsageError(f"--budgets: expected integers separated by commas, got "
                         f"{budgets!r}") from None
    if not bset or bset[0] < 2:
        raise UsageError(f"--budgets: each budget must be at least 2, got {budgets!r}")
    if quick:
        seeds, functions, bset, ablations = 1, 1, (20, 40), False
    have = peers_available()
    missing = [p for p in PEERS if not have[p]]
    if missing and not skip_missing:
        raise UsageError(MISSING)
    peers = [p for p in PEERS if have[p]]
    ours = [m for m in OURS if ablations or m in ("default", "CARLA+", "ESCARLA")]
    machine_names = simulated_profiles() if machines else []
    logging.getLogger("carlatune").setLevel(logging.ERROR)
    start = time.perf_counter()
    results = bench(seeds, functions, bset, seed, jobs, machine_names, ours, peers,
                  scan=0 if quick else 101)
    settings = {"seed": seed, "seeds": seeds, "functions": functions, "budgets": list(bset),
                "jobs": jobs, "machines": machine_names, "peers": peers,
                "missing": missing, "seconds": round(time.perf_counter() - start, 1)}
    if as_json:
        click.echo(json.dumps({"settings": settings, "problems": results}, indent=1))
        return
    if missing:
        click.echo(f"note: left out (not installed): {', '.join(missing)}")
    click.echo(render(results, bset, settings))
    click.echo(render_summary(results, bset, peers))


def render_summary(results: Mapping[str, Any], budgets: Sequence[int],
                   peers: Sequence[str]) -> str:
    """The issue's target per budget and group: the default's ratio (geometric mean over
    the problems of the group) and its worst final regret."""
    head = ["budget", "group", "default ratio (geo mean)", "worst ratio", "worst final",
            "best-peer final (mean)"]
    body = []
    for b in budgets:
        by_group: dict[str, list[tuple[float, float, float]]] = {}
        for entry in results.values():
            rows = entry["budgets"].get(str(b), {})
            d = rows.get("default")
            if d is None or d["ratio"] is None:
                continue
            by_group.setdefault(entry["group"], []).append(
                (d["ratio"], d["final"], d["best_peer_final"] or 0.0))
        for g, vals in sorted(by_group.items()):
            ratios = [v[0] for v in vals]
            body.append([str(b), g, f"{math.exp(np.mean(np.log(ratios))):.2f}",
                         f"{max(ratios):.2f}", f"{max(v[1] for v in vals):.4f}",
                         f"{np.mean([v[2] for v in vals]):.4f}"])
    if not peers:
        return "no peer installed: no ratios"
    return table("Target check (the default learner against the best peer)", head, body)


__all__ = ["BUDGETS", "OURS", "PEERS", "bench", "command", "peers_available", "summarize"]

