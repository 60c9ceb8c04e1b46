"""``carlatune bench peers``: the project's learners against black-box optimizers, same problems.

Problems: the thesis's rho1-rho8, ``--functions`` random functions of each of rho9-rho12
(seeded), and a dry run of every built-in profile whose machine has a simulated plant
(all its parameters, every agent's, one joint action per trial; ``--machine-seeds`` seeds,
as many as the functions' by default: 5 left ratios near 1 on the wrong side).
``--only`` keeps the named problems, ``--no-functions`` / ``--no-machines`` drop a kind.
Methods: the default learner (``carla-budget``) and its ablations (one idea switched off
each), ``--variant LABEL=JSON`` columns (the default learner with other options, or
another learner), the thesis's CARLA+, on problems with several parameters ESCARLA (its
phases from the budget hint), and on a machine whose profile sets another learner or
other options that learner (``profile``), against Optuna's TPE and CMA-ES samplers,
pycma's CMA-ES, nevergrad's NGOpt (told noisy, and told noise-free: ``NGOpt-nf``) and
OnePlusOne and scikit-optimize's GP-BO (optional:
``pip install 'carlatune[peers]'``). Every method sees the same
problems with the same seeds (learner seed, noise stream, plant seed) in one run.

Scoring. Rewards are normalized to [0, 1] per problem: ``(r - lo) / (hi - lo)``. For a test
function ``lo``/``hi`` are the minimum and maximum of its noise-free expectation over the
domain (a dense grid), and every trial is scored by that expectation at its action
(noise moves what the learner is told, not the score). For a machine (any number of
parameters: :mod:`carlatune.bench.peers_machines`), ``lo`` is the smallest trial reward
measured by any method and seed, ``hi`` the best answer known: the largest median over
the seeds of a method's recommendation at a budget (each scored as a mean of three trials)
or of the machine's known optimum (bench/references.py) where it has one; a trial is
scored by its measured reward (a lucky trial or answer above ``hi`` has no regret). Regret
of a trial is ``1 - normalized reward``; per budget B a method gets the cumulative regret
of its first B trials and the final regret of its recommendation after B trials (a
noise-free expectation, or the mean of a few dry-run trials at the recommended values on a
copy of the plant). The project's learners are run once per budget (their schedule depends
on it); the peers, whose behaviour does not depend on the budget, run once for the largest
budget and are read at each budget.

Failures. A machine's trial that fails or is aborted (the trial protocol's status) is told
to every method as failed: the project's learners through ``tell_failed``, Optuna's
samplers as ``state=FAIL``; pycma, which has no such state, is told the worst reward told
so far. It is scored by the profile's ``reward.failed`` (or the worst reward measured), as
the tuner journals it. With ``--aborts Q`` a test function's trial whose noise-free
expectation lies in the lowest share ``Q`` of the function's range fails the same way (as
a trial that leaves its envelope), scored by that expectation. A ``--variant`` with a
``failed_reward`` key tells its learner that reward for a failed trial instead (how the
tuner told failures before ``tell_failed``).

Peers. TPE: ``TPESampler(seed)``; Optuna CMA-ES: ``CmaEsSampler(seed, x0)``; pycma:
``CMAEvolutionStrategy(x0, 0.25, bounds [0, 1])`` asked and told one solution at a time,
recommending its ``xfavorite``; the Optuna samplers recommend their best trial. With a
baseline (machines) every method starts from it: the learners' warm start, CMA-ES's x0, a
first TPE trial enqueued at it; without one (test functions) the CMA-ES start at the
centre. Neither CMA-ES runs in one dimension (pycma refuses it; Optuna's sampler falls
back to random sampling), so 1-D problems get a second, ignored coordinate for them.
NGOpt, NGOpt-nf, OnePlusOne and GP-BO: :mod:`carlatune.bench.peers_nevergrad_gp` (NGOpt
picks its optimizer from the budget, so both its columns run once per budget, as the
learners do).
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import json
import math
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import click
import numpy as np

from carlatune.bench.executor import Executor, ray_option, run_jobs
from carlatune.bench.learners import table
from carlatune.bench.peers_machines import MachineEvaluator, reference_score
from carlatune.bench.peers_nevergrad_gp import BUDGETED, LABELS, GPPeer, NevergradPeer, make_peer
from carlatune.bench.quiet import quiet_runs
from carlatune.bench.testfunctions import FIXED, RANDOM_KINDS, TestFunction, random_functions
from carlatune.clitypes import SEED
from carlatune.errors import UsageError
from carlatune.learners import make_learner
from carlatune.names import suggest

BUDGETS = (50, 100, 300)
PEERS = ("TPE", "optuna-CMA", "pycma", "NGOpt", "NGOpt-nf", "OnePlusOne", "GP-BO")
#: the project's learners: label -> (kind, options); ablations switch off one idea each
OURS: dict[str, tuple[str, dict[str, Any]]] = {
    "default": ("carla-budget", {}),
    "-warm": ("carla-budget", {"warm_start": False}),
    "-together": ("carla-budget", {"warm_together": False}),
    "-penalty": ("carla-budget", {"penalty": False}),
    # the spreading rate fixed at its initial value
    "-schedule": ("carla-budget", {"spread_end": 0.2}),
    "-clip": ("carla-budget", {"clip_outliers": None}),
    "-local": ("carla-budget", {"local_start": False}),
    "CARLA+": ("carla", {}),
    "ESCARLA": ("escarla", {}),
    # a machine's own learner and options, where its profile sets other than the default's
    "profile": ("", {}),
}
#: the key of a --variant's JSON that tells its learner a reward for a failed trial
FAILED_REWARD = "failed_reward"
MACHINE_SEEDS = 10  # 5 left ratios near 1 on the wrong side (docs/performance.md)
#: problem groups, as the issue names them
GROUPS = {"rho1": "smooth", "rho2": "smooth", "rho3": "smooth", "rho4": "noisy",
          "rho5": "noisy", "rho6": "noisy", "rho7": "game", "rho8": "game", "rho9": "smooth",
          "rho10": "noisy", "rho11": "noisy", "rho12": "game"}

MISSING = ("the peers need optuna, cmaes, cma, nevergrad, fcmaes and scikit-optimize: "
           "pip install 'carlatune[peers]' (or run with --skip-missing)")


def peers_available() -> dict[str, bool]:
    have = {m: importlib.util.find_spec(m) is not None
            for m in ("optuna", "cmaes", "cma", "nevergrad", "fcmaes", "skopt", "sklearn")}
    # NGOpt's choice on a noisy problem in one dimension runs fcmaes's CMA-ES; its
    # noise-free MetaModel fits its quadratic with scikit-learn
    return {"TPE": have["optuna"], "optuna-CMA": have["optuna"] and have["cmaes"],
            "pycma": have["cma"], "NGOpt": have["nevergrad"] and have["fcmaes"],
            "NGOpt-nf": have["nevergrad"] and have["sklearn"],
            "OnePlusOne": have["nevergrad"], "GP-BO": have["skopt"]}


# -- problems ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class ProblemRef:
    """Enough to rebuild a problem in a worker process."""

    family: str          # "fixed", "random" or "machine"
    name: str            # rho1..., rho9..., a profile name, or a profile file as given
    index: int = 0
    count: int = 0
    seed: int = 0
    #: a machine row's profile file, its absolute path ("": the built-in profile ``name``)
    source: str = ""
    #: the process model a profile file's loop runs against, its ``driver.sim`` section as
    #: JSON ("": the profile's own plant; a string, so that the reference stays hashable)
    model: str = ""

    @property
    def profile(self) -> str:
        """What :func:`carlatune.profile.load_profile` loads for a machine row."""
        return self.source or self.name

    @property
    def label(self) -> str:
        return f"{self.name}#{self.index}" if self.family == "random" else self.name

    @property
    def group(self) -> str:
        return "machine" if self.family == "machine" else GROUPS[self.name]


class Evaluator(Protocol):
    """One problem for one seed: bounds, baseline, and a reward for a candidate."""

    bounds: dict[str, tuple[float, float]]
    baseline: dict[str, float] | None

    def observe(self, cand: Mapping[str, float], k: int) -> tuple[float | None, float]:
        """(reward told to the method, None for a failed trial; score of the trial)."""

    def score(self, cand: Mapping[str, float]) -> float:
        """Score of a recommendation."""

    def close(self) -> None:
        """Release what the problem holds (a machine's driver)."""


class FunctionEvaluator:
    """A test function; with ``abort_below`` (an expectation) a trial whose noise-free
    expectation is below it fails, as a trial that leaves its envelope."""

    def __init__(self, fn: TestFunction, seed: int, abort_below: float | None = None) -> None:
        self.fn = fn
        self.abort_below = abort_below
        self.names = ["u"] if fn.dim == 1 else ["u1", "u2"]
        self.bounds = {n: (0.0, 1.0) for n in self.names}
        self.baseline: dict[str, float] | None = None
        self.noise = np.random.default_rng(seed + 7919)

    def _u(self, cand: Mapping[str, float]) -> Any:
        return cand["u"] if self.fn.dim == 1 else [cand[n] for n in self.names]

    def observe(self, cand: Mapping[str, float], k: int) -> tuple[float | None, float]:
        u = self._u(cand)
        told = self.fn.sample(u, self.noise, k)  # drawn either way: the same noise stream
        expected = float(self.fn.expected(u, k))
        if self.abort_below is not None and expected < self.abort_below:
            return None, expected
        return told, expected

    def score(self, cand: Mapping[str, float]) -> float:
        return float(self.fn.expected(self._u(cand), 0))

    def close(self) -> None:
        return None


def evaluator(ref: ProblemRef, seed: int, aborts: float = 0.0) -> Evaluator:
    """The problem ``ref`` for ``seed``; on a test function, with ``aborts`` > 0, the
    trials in the lowest share ``aborts`` of its range fail."""
    if ref.family == "machine":
        return MachineEvaluator(ref.profile, seed,
                                json.loads(ref.model) if ref.model else None)
    below = None
    if aborts > 0:
        lo, hi = function_range(ref)
        below = lo + aborts * (hi - lo)
    if ref.family == "fixed":
        return FunctionEvaluator(FIXED[ref.name], seed, below)
    return FunctionEvaluator(random_functions(ref.name, ref.count, ref.seed)[ref.index],
                             seed + 1000 * ref.index, below)


@functools.cache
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


# -- methods ----------------------------------------------------------------------------------

Trace = dict[str, Any]   # {"scores": [...], "recommended": {budget: score}}
Spec = tuple[str, dict[str, Any]]   # a learner's kind and options


def learner_spec(label: str, ev: Evaluator, spec: Spec | None = None) -> Spec:
    if label == "profile":
        assert isinstance(ev, MachineEvaluator)
        return ev.profile.learner.type, dict(ev.profile.learner.options)
    kind, options = spec or OURS[label]
    return kind, dict(options)


def run_ours(label: str, ref: ProblemRef, seed: int, budget: int, aborts: float = 0.0,
             spec: Spec | None = None) -> Trace:
    """One run of a project learner (``spec``, else the one :data:`OURS` names ``label``)."""
    ev = evaluator(ref, seed, aborts)
    try:
        kind, options = learner_spec(label, ev, spec)
        failed_reward = options.pop(FAILED_REWARD, None)
        hints = {"trials": budget, "baseline": ev.baseline}
        learner = make_learner(kind, ev.bounds, seed=seed, hints=hints, **options)
        scores = []
        for k in range(budget):
            cand = learner.ask()
            told, scored = ev.observe(cand, k)
            if told is not None:
                learner.tell(cand, told)
            elif failed_reward is not None:
                learner.tell(cand, float(failed_reward))
            else:
                learner.tell_failed(cand)
            scores.append(scored)
        return {"scores": scores, "recommended": {budget: ev.score(learner.recommend())}}
    finally:
        ev.close()


class Peer:
    """ask/tell over unit coordinates (padded to two for the CMA-ES in one dimension)."""

    def ask(self) -> list[float]:
        raise NotImplementedError

    def tell(self, x: list[float], reward: float | None) -> None:
        """Tell the reward of ``x``, None for a failed trial."""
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

    def tell(self, x: list[float], reward: float | None) -> None:
        import optuna

        if reward is None:
            self.study.tell(self.trial, state=optuna.trial.TrialState.FAIL)
        else:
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
        self.worst: float | None = None

    def ask(self) -> list[float]:
        if not self.queue:
            self.queue = list(self.es.ask())
        return [float(v) for v in self.queue.pop(0)]

    def tell(self, x: list[float], reward: float | None) -> None:
        if reward is None:
            # pycma has no failed state: the worst reward told so far stands in
            reward = 0.0 if self.worst is None else self.worst
        self.worst = reward if self.worst is None else min(self.worst, reward)
        self.told.append((np.asarray(x), -reward))  # pycma minimizes
        if not self.queue:
            xs, fs = zip(*self.told, strict=True)
            self.es.tell(list(xs), list(fs))
            self.told = []

    def recommend(self) -> list[float]:
        return [float(v) for v in np.clip(self.es.result.xfavorite, 0.0, 1.0)]


def run_peer(label: str, ref: ProblemRef, seed: int, budgets: Sequence[int],
             aborts: float = 0.0) -> Trace:
    ev = evaluator(ref, seed, aborts)
    try:
        names = list(ev.bounds)
        lows = np.array([ev.bounds[n][0] for n in names])
        spans = np.array([ev.bounds[n][1] - ev.bounds[n][0] for n in names])
        x0 = None if ev.baseline is None else \
            [float((ev.baseline[n] - lows[i]) / spans[i]) for i, n in enumerate(names)]
        pad = 1 if len(names) == 1 and label in ("optuna-CMA", "pycma") else 0
        if pad and x0 is not None:
            x0 = [*x0, 0.5]
        dim = len(names) + pad
        peer: Peer | NevergradPeer | GPPeer
        if label in LABELS:
            peer = make_peer(label, dim, seed, x0, max(budgets))
        else:
            peer = PycmaPeer(dim, seed, x0) if label == "pycma" else \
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


# label, problem, seed, budgets, the share of aborted trials of a test function, and the
# learner of a --variant column (it travels with the job: a worker process does not see
# the command line)
Job = tuple[str, ProblemRef, int, tuple[int, ...], float, Spec | None]
Result = tuple[str, str, int, tuple[int, ...], Trace]


def _one_blas_thread() -> contextlib.AbstractContextManager[object]:
    """One BLAS thread for a job (threadpoolctl, which the peers extra brings): the worker
    processes are the parallelism, and a multi-threaded BLAS may sum in another order from
    run to run, so that a job would not give the same numbers on every executor (Ray's
    workers run with one thread, a process pool's with the machine's)."""
    if importlib.util.find_spec("threadpoolctl") is None:
        return contextlib.nullcontext()
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1)


def _job(job: Job) -> list[Result]:
    """One job's result; its trace carries the job's seconds."""
    label, ref, seed, budgets, aborts, spec = job
    start = time.perf_counter()
    with _one_blas_thread():
        trace = run_peer(label, ref, seed, budgets, aborts) if label in PEERS else \
            run_ours(label, ref, seed, budgets[0], aborts, spec)
    trace["seconds"] = time.perf_counter() - start
    return [(label, ref.label, seed, budgets, trace)]


# -- the run ----------------------------------------------------------------------------------

FIXED_NAMES = ("rho1", "rho2", "rho3", "rho4", "rho5", "rho6", "rho7", "rho8")


def problems(functions: int, seed: int, machines: Sequence[str],
             with_functions: bool = True, only: Sequence[str] = (),
             files: Sequence[ProblemRef] = ()) -> list[ProblemRef]:
    """The problems of a run; ``only`` keeps those named (a function or a machine).
    ``files``: the machine rows of profile files (:func:`profile_files`)."""
    out: list[ProblemRef] = []
    if with_functions:
        out += [ProblemRef("fixed", n) for n in FIXED_NAMES]
        out += [ProblemRef("random", k, i, functions, seed) for k in RANDOM_KINDS
                for i in range(functions)]
    out += [ProblemRef("machine", m) for m in machines]
    out += files
    return [r for r in out if not only or r.name in only]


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


def has_own_learner(ref: ProblemRef, ours: Sequence[str] = ("default",)) -> bool:
    """Whether a machine's profile asks for a learner that none of the :data:`OURS` columns
    of ``ours`` already is. A ``--variant`` column never stands in for it: the target
    check reads the machine as run from the ``profile`` column."""
    if ref.family != "machine":
        return False
    from carlatune.profile import load_profile

    spec = load_profile(ref.profile).learner
    return all((spec.type, dict(spec.options)) != OURS[m] for m in ours
               if m in OURS and m != "profile")


def methods_for(ref: ProblemRef, dim: int, ours: Sequence[str],
                peers: Sequence[str]) -> list[str]:
    return [m for m in ours if (m != "ESCARLA" or dim > 1)
            and (m != "profile" or has_own_learner(ref, ours))] + list(peers)


def dim_of(ref: ProblemRef) -> int:
    if ref.family == "fixed":
        return FIXED[ref.name].dim
    if ref.family == "random":
        return 2 if ref.name == "rho12" else 1
    from carlatune.profile import load_profile

    return len(load_profile(ref.profile).bounds)


def _cost(job: Job) -> float:
    """A job's rough cost, to start the longest first (so two workers finish together)."""
    label, ref, _, budgets, _, _ = job
    return max(budgets) * (3 if ref.family == "machine" else 1) * \
        (4 if label in ("TPE", "GP-BO") else 1)


def bench(seeds: int, functions: int, budgets: Sequence[int], seed: int,
          workers: int | Executor,
          machines: Sequence[str], ours: Sequence[str], peers: Sequence[str],
          machine_seeds: int | None = None, with_functions: bool = True,
          only: Sequence[str] = (), aborts: float = 0.0,
          variants: Mapping[str, Spec] | None = None,
          files: Sequence[ProblemRef] = ()) -> dict[str, Any]:
    """Every method of ``ours`` (labels of :data:`OURS` or of ``variants``) and ``peers`` on
    every problem, scored (:func:`summarize`); ``files`` as :func:`problems` takes it."""
    variants = dict(variants or {})
    refs = problems(functions, seed, machines, with_functions, only, files)
    n_seeds = {ref.label: machine_seeds if ref.family == "machine" and machine_seeds
               else seeds for ref in refs}
    jobs: list[Job] = []
    for ref in refs:
        for label in methods_for(ref, dim_of(ref), ours, peers):
            for s in range(seed, seed + n_seeds[ref.label]):
                if label in BUDGETED:
                    jobs.extend((label, ref, s, (b,), aborts, None) for b in budgets)
                elif label in PEERS:
                    jobs.append((label, ref, s, tuple(budgets), aborts, None))
                else:
                    jobs.extend((label, ref, s, (b,), aborts, variants.get(label))
                                for b in budgets)
    jobs.sort(key=lambda j: -_cost(j))
    results = [r for batch in run_jobs(_job, jobs, workers) for r in batch]
    ranges: dict[str, tuple[float, float]] = {}
    references: dict[str, list[float]] = {}
    for ref in refs:
        if ref.family == "machine":
            # a known optimum is a built-in machine's (a file's plant may be none of them)
            refs_scored = [] if ref.source else [
                reference_score(ref.profile, s) for s in range(seed, seed + n_seeds[ref.label])]
            known = [v for v in refs_scored if v is not None]
            references[ref.label] = known
            ranges[ref.label] = machine_range(
                [r for r in results if r[1] == ref.label], known)
        else:
            ranges[ref.label] = function_range(ref)
    out = summarize(refs, results, ranges, budgets, ours, peers)
    for ref in refs:
        if ref.family == "machine":
            entry = out[ref.label]
            lo, hi = ranges[ref.label]
            entry["range"] = {"lo": lo, "hi": hi, "reference": (
                float(np.median(references[ref.label])) if references[ref.label] else None)}
            entry["seeds"] = n_seeds[ref.label]
    return out


def machine_range(results: Sequence[Any], known: Sequence[float]) -> tuple[float, float]:
    """(lo, hi) of a machine from its runs: the worst trial of any method and seed, and the
    best answer known, its median over the seeds (a method's recommendation at a budget, or
    the known optimum). Not a single trial's or recommendation's: on a noisy plant the
    largest of hundreds of noisy scores lies far above any answer and would set every
    regret, the best method's included. Not the mean over the seeds either: one seed's
    answer credited with a windfall (a tractor turn's recovery) set the mean, so ``hi`` and
    every ratio of the machine moved with the set of methods in the run."""
    lows: list[float] = []
    answers: dict[tuple[str, int], list[float]] = {}
    for label, _name, _seed, _budgets, tr in results:
        lows += tr["scores"]
        for b, v in tr["recommended"].items():
            answers.setdefault((label, int(b)), []).append(v)
    highs = [float(np.median(v)) for v in answers.values()]
    if known:
        highs.append(float(np.median(known)))
    return min(lows), max(highs)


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
            a = acc.setdefault(key, {"cum": [], "final": [], "seconds": []})
            a["cum"].append(float(np.sum(regret[:b])))
            a["seconds"].append(float(tr.get("seconds", 0.0)))
            a["final"].append(min(1.0, max(0.0, (hi - tr["recommended"][b]) / span)))
    out: dict[str, Any] = {}
    for (prob, label, b), a in acc.items():
        entry = out.setdefault(prob, {"group": group[prob], "budgets": {}, "seconds": 0.0})
        # a peer's one run serves every budget: count its time once
        entry["seconds"] += float(np.sum(a["seconds"])) if label not in PEERS or \
            label in BUDGETED or b == max(budgets) else 0.0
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
    # the peers first, in one order whichever job finished first
    methods = [p for p in PEERS if p in methods] + [m for m in methods if m not in PEERS]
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


def render_cost(results: Mapping[str, Any]) -> str:
    """Worker seconds per machine (every method, seed and budget), to plan a re-run."""
    body = [[name, str(e["seeds"]), f"{e['seconds']:.1f}",
             "" if e["range"]["reference"] is None else f"{e['range']['reference']:.4g}",
             f"{e['range']['lo']:.4g}", f"{e['range']['hi']:.4g}"]
            for name, e in results.items() if e["group"] == "machine"]
    if not body:
        return ""
    return table("Machines: cost (worker seconds, all methods) and normalization range",
                 ["machine", "seeds", "seconds", "known optimum (median)", "lo", "hi"], body)


def parse_variants(texts: Sequence[str]) -> dict[str, Spec]:
    """``--variant LABEL=JSON`` values as label -> (kind, options), each checked by building
    its learner once, so that a bad one stops the command before any run."""
    from carlatune.bench.machines import json_object

    out: dict[str, Spec] = {}
    taken = {*OURS, *PEERS}
    for text in texts:
        label, sep, body = text.partition("=")
        label = label.strip()
        if not sep or not label:
            raise UsageError(f"--variant: expected LABEL=JSON, got {text!r}")
        if label in taken or label in out:
            raise UsageError(f"--variant: label {label!r} is already a column; pick another")
        options = json_object(f"--variant {label}", body) or {}
        kind = str(options.pop("kind", OURS["default"][0]))
        failed = options.get(FAILED_REWARD)
        if FAILED_REWARD in options and (isinstance(failed, bool) or
                                         not isinstance(failed, int | float)
                                         or not math.isfinite(failed)):
            raise UsageError(f"--variant {label}: {FAILED_REWARD!r} must be a finite number, "
                             f"got {failed!r}")
        checked = {k: v for k, v in options.items() if k != FAILED_REWARD}
        try:
            make_learner(kind, {"x": (0.0, 1.0), "y": (0.0, 1.0)}, seed=0, **checked)
        except UsageError as exc:
            raise UsageError(f"--variant {label}: {exc}") from None
        out[label] = (kind, options)
    return out


def _known_problems() -> list[str]:
    return [*FIXED_NAMES, *RANDOM_KINDS, *simulated_profiles()]


def _is_profile_file(name: str) -> bool:
    # by its name alone, as a profile argument is told from a built-in name, but for a file
    # of that name in the working directory: a file called rho1 there leaves rho1 the function
    return Path(name).suffix in (".yaml", ".yml") or "/" in name


def profile_files(only: Sequence[str], model: str | None = None) -> list[ProblemRef]:
    """The machine rows of the ``--only`` names that are profile files, by the path as
    given. Each must be a profile a dry run can drive (its own simulated plant, or the one
    its ``machine`` names; with ``model``, a process model as ``dry-run --model`` takes it):
    a benchmark's thousands of trials are all dry runs."""
    from carlatune import process_model
    from carlatune.profile import load_profile
    from carlatune.session import DRY_RUN, build_driver

    parsed = None if model is None else process_model.parse_model(model)
    out: list[ProblemRef] = []
    for given in only:
        if not _is_profile_file(given) or any(r.name == given for r in out):
            continue
        path = Path(given)
        if not path.is_file():
            raise UsageError(f"--only: no profile file {given!r}")
        profile = load_profile(path)
        simulated = None if parsed is None else process_model.plant_config(parsed, profile)
        try:
            build_driver(profile, DRY_RUN, 0, simulated)   # built, not opened
        except UsageError as err:
            raise UsageError(f"--only: {err}") from None
        out.append(ProblemRef("machine", given, source=str(path.resolve()),
                              model="" if simulated is None
                              else json.dumps(simulated, sort_keys=True)))
    if model is not None and not out:
        raise UsageError("--model: it simulates the loop of a profile file: name one with "
                         "--only FILE")
    return out


@click.command("peers")
@click.option("--seeds", type=click.IntRange(1), default=10, show_default=True,
              help="Seeds per problem and method.")
@click.option("--machine-seeds", type=click.IntRange(1), default=MACHINE_SEEDS,
              show_default=True, help="Seeds per machine (its dry runs are the slow part).")
@click.option("--functions", type=click.IntRange(1), default=10, show_default=True,
              help="Random functions per kind (rho9-rho12).")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--budgets", default=",".join(map(str, BUDGETS)), show_default=True,
              help="Trial budgets, comma-separated.")
@click.option("--jobs", type=click.IntRange(1), default=2, show_default=True,
              help="Worker processes (with --ray: the CPUs of a 'local' instance only).")
@ray_option
@click.option("--only", multiple=True, metavar="NAME",
              help="Only this problem: a built-in machine profile, a function, "
              "rho1-rho12, or a profile file a dry run can drive, which is a machine row "
              "even with --no-machines (repeatable; on a cluster every node must have "
              "the file at the same absolute path).")
@click.option("--model", metavar="SPEC",
              help="A process model (KIND:KEY=VALUE,... or a model file, as dry-run --model "
              "takes it) the loops of the --only profile files run against instead of "
              "their own plants.")
@click.option("--no-functions", is_flag=True,
              help="Leave out the test functions rho1-rho12 (machines only).")
@click.option("--machines/--no-machines", default=True, show_default=True,
              help="The dry runs of the built-in simulated profiles.")
@click.option("--ablations/--no-ablations", default=True, show_default=True,
              help="Also the default learner with one idea switched off.")
@click.option("--aborts", type=click.FloatRange(0.0, 1.0, max_open=True), default=0.0,
              show_default=True, help="Fail a test function's trials in this lowest share "
              "of its range (as trials that leave their envelope).")
@click.option("--variant", "variant_texts", multiple=True, metavar="LABEL=JSON",
              help="Also the default learner with these options, as a column LABEL, e.g. "
              "'a1.1={\"alpha\": 1.1}' (a \"kind\" key names another learner; "
              "repeatable).")
@click.option("--skip-missing", is_flag=True,
              help="Leave out the peers whose library is not installed (with a note).")
@click.option("--quick", is_flag=True, help="A smoke test: 1 seed, 1 function per kind, "
              "budgets 20 and 40, no ablations.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of tables.")
def command(seeds: int, machine_seeds: int, functions: int, seed: int, budgets: str,
            jobs: int, ray_address: str | None, only: tuple[str, ...], model: str | None,
            no_functions: bool,
            machines: bool, ablations: bool, aborts: float, variant_texts: tuple[str, ...],
            skip_missing: bool, quick: bool, as_json: bool) -> None:
    """The default learner, CARLA+ and ESCARLA against Optuna (TPE, CMA-ES), pycma,
    nevergrad (NGOpt told noisy and noise-free, OnePlusOne) and scikit-optimize (GP-BO)."""
    try:
        bset = tuple(sorted({int(b) for b in budgets.split(",") if b.strip()}))
    except ValueError:
        raise UsageError(f"--budgets: expected integers separated by commas, got "
                         f"{budgets!r}") from None
    if not bset or bset[0] < 2:
        raise UsageError(f"--budgets: each budget must be at least 2, got {budgets!r}")
    with_functions = not no_functions
    known = _known_problems()
    files = profile_files(only, model)
    for name in only:
        if name not in known and name not in [f.name for f in files]:
            raise UsageError(f"--only: no problem {name!r}{suggest(name, known)}; known: "
                             f"{', '.join(known)}")
    variants = parse_variants(variant_texts)
    if quick:
        seeds, machine_seeds, functions, bset, ablations = 1, 1, 1, (20, 40), False
    have = peers_available()
    missing = [p for p in PEERS if not have[p]]
    if missing and not skip_missing:
        raise UsageError(MISSING)
    peers = [p for p in PEERS if have[p]]
    ours = [m for m in OURS if ablations or m in ("default", "CARLA+", "ESCARLA", "profile")]
    # the variants' columns follow the default's (and its ablations')
    at = ours.index("CARLA+")
    ours[at:at] = list(variants)
    machine_names = simulated_profiles() if machines else []
    where = Executor(workers=jobs, ray=ray_address)
    start = time.perf_counter()
    with quiet_runs():
        results = bench(seeds, functions, bset, seed, where, machine_names, ours, peers,
                        machine_seeds=machine_seeds, with_functions=with_functions, only=only,
                        aborts=aborts, variants=variants, files=files)
    if not results:
        raise UsageError("nothing to run: --only names no problem that "
                         "--no-functions/--no-machines leave in")
    settings = {"seed": seed, "seeds": seeds, "machine_seeds": machine_seeds,
                "functions": functions if with_functions else 0, "budgets": list(bset),
                "jobs": jobs, "ray": ray_address,
                "machines": [m for m in [*machine_names, *(f.name for f in files)]
                             if m in results],
                "model": model,
                "peers": peers, "missing": missing, "aborts": aborts,
                "variants": {k: {"kind": v[0], **v[1]} for k, v in variants.items()},
                "seconds": round(time.perf_counter() - start, 1)}
    if as_json:
        click.echo(json.dumps({"settings": settings, "problems": results}, indent=1))
        return
    if missing:
        click.echo(f"note: left out (not installed): {', '.join(missing)}")
    click.echo(render(results, bset, settings))
    cost = render_cost(results)
    if cost:
        click.echo(cost + "\n")
    click.echo(render_summary(results, bset, peers))


def render_summary(results: Mapping[str, Any], budgets: Sequence[int],
                   peers: Sequence[str]) -> str:
    """The issue's target per budget and group: the default's ratio (geometric mean over
    the problems of the group), its worst ratio and its worst final regret; and for the
    machines the same ratios of what ``carlatune run`` uses there (the profile's own
    learner where it sets one, else the default)."""
    head = ["budget", "group", "default ratio (geo mean)", "worst ratio", "worst final",
            "best-peer final (mean)", "as run: geo mean", "as run: worst"]
    body = []
    for b in budgets:
        by_group: dict[str, list[tuple[float, float, float, float]]] = {}
        for entry in results.values():
            rows = entry["budgets"].get(str(b), {})
            d = rows.get("default")
            if d is None or d["ratio"] is None:
                continue
            own = rows.get("profile")
            as_run = own["ratio"] if own is not None and own["ratio"] is not None \
                else d["ratio"]
            by_group.setdefault(entry["group"], []).append(
                (d["ratio"], d["final"], d["best_peer_final"] or 0.0, as_run))
        for g, vals in sorted(by_group.items()):
            ratios = [v[0] for v in vals]
            run = [v[3] for v in vals]
            body.append([str(b), g, f"{_geo(ratios):.2f}", f"{max(ratios):.2f}",
                         f"{max(v[1] for v in vals):.4f}",
                         f"{np.mean([v[2] for v in vals]):.4f}",
                         f"{_geo(run):.2f}" if g == "machine" else "",
                         f"{max(run):.2f}" if g == "machine" else ""])
    if not peers:
        return "no peer installed: no ratios"
    return table("Target check (the default learner against the best peer)", head, body)


def _geo(values: Sequence[float]) -> float:
    return math.exp(float(np.mean(np.log(values))))


__all__ = ["BUDGETS", "OURS", "PEERS", "bench", "command", "peers_available", "summarize"]

