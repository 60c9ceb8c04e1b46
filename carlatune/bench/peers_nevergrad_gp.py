"""Nevergrad's NGOpt (told noisy, and told noise-free: ``NGOpt-nf``) and OnePlusOne, and
scikit-optimize's GP-BO: peers of ``bench peers``.

Each works, as the other peers do, in unit coordinates ([0, 1] per parameter) and maximizes
(nevergrad and scikit-optimize minimize: they are told ``-reward``).

Nevergrad (:class:`NevergradPeer`): ``ng.p.Array(init=x0, lower=0, upper=1)`` (its sigma
then is a sixth of the range) with ``function.deterministic = False``, which is how
nevergrad is told that the function is noisy (its own noisy benchmarks do the same); NGOpt
picks its optimizer from that, the dimension and the budget, so it gets the budget of the
run (and runs once per budget: :data:`BUDGETED`). The NGOpt and OnePlusOne columns are
told noisy on every problem, the noise-free test functions included: a machine's reward
is a measurement and the other peers are not told either. The baseline, where there is
one, is the prior's centre and the first trial (``suggest``); the recommendation is
nevergrad's ``recommend()`` (under noise the best point by its pessimistic estimate).

``NGOpt-nf`` is NGOpt left at nevergrad's default, ``function.deterministic = True`` (the
function told noise-free), otherwise as NGOpt. It then picks Cobyla up to 50 trials a
parameter and a ``MetaModel`` (over OnePlusOne or a CMA-ES) from there to 500 a parameter;
nevergrad 1.0.12's metamodel fails on numpy 2.4, so its asks run inside
:func:`carlatune.bench.nevergrad_metamodel_shim.metamodel_float`, which keeps NGOpt's pick
as it is and makes the metamodel's one failing conversion work.

GP-BO (:class:`GPPeer`): ``skopt.Optimizer`` with its GP (Matern 5/2 with a white-noise
term, ``normalize_y``), expected improvement, ``n_initial_points=10`` (the baseline, where
there is one, told as the first of them). Stock, a step costs seconds at 100-300 points;
the cheap configuration: the acquisition minimized over ``GP_POINTS`` sampled points
(``acq_optimizer="sampling"``) instead of L-BFGS from 10000 samples, only the latest
model kept, and the kernel's hyperparameters refitted (marginal likelihood, two restarts)
every ``GP_REFIT`` trials, the kernel held fixed in between. It recommends the told point
of best posterior mean (the best told reward before the first model).
"""

from __future__ import annotations

import contextlib
import functools
import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np

#: the peers of this module, by label
LABELS = ("NGOpt", "NGOpt-nf", "OnePlusOne", "GP-BO")
#: peers whose behaviour depends on the budget they are given: run once per budget
BUDGETED = ("NGOpt", "NGOpt-nf")
#: nevergrad peers told the function is noise-free (nevergrad's default), by label, with
#: the nevergrad optimizer each runs
NOISE_FREE = {"NGOpt-nf": "NGOpt"}
#: GP-BO: sampled points the acquisition is minimized over, trials between hyperparameter fits
GP_POINTS = 1000
GP_REFIT = 20
GP_INITIAL = 10
#: what scipy's COBYLA warns of nevergrad's call (nevergrad 1.0.12, recastlib): ``tol=0``,
#: which COBYLA replaces by 1e-6 (RHOEND), and, on a restart with the budget's last few
#: evaluations, a ``maxiter`` below dimension + 2, which COBYLA raises to that (MAXFUN);
#: nevergrad asks no more than its budget all the same
COBYLA_RESTART = r"COBYLA: Invalid (MAXFUN|RHOEND)"


@contextlib.contextmanager
def _cma_configs_kept() -> Iterator[None]:
    """Nevergrad's CMA-ES, in one dimension, switches its configuration to fcmaes by
    setting ``fcmaes = True`` on that configuration, and the configuration is a module-wide
    object (``DiagonalCMA`` in NGOpt's noisy chain): every later CMA-ES of that kind in the
    process, in any dimension, would then run fcmaes instead of pycma. A job's numbers would
    depend on whether its worker had run a one-parameter job before (so a process pool and
    Ray gave different cells). Each call into nevergrad puts the flags back as they were;
    inside a one-parameter run nevergrad sets it again on its next access, as it would."""
    saved = [(c, c.fcmaes) for c in _shared_cma_configs()]
    try:
        yield
    finally:
        for config, fcmaes in saved:
            config.fcmaes = fcmaes


@contextlib.contextmanager
def _pycma_seeded(seeds: Iterator[int]) -> Iterator[None]:
    """pycma's ``fmin`` given a seed from ``seeds`` where its caller gives none. Nevergrad's
    ``CmaFmin2`` (NGOpt's choice in two or more dimensions at a few hundred trials without
    noise: a metamodel over it) calls ``cma.fmin`` without one, and pycma then seeds numpy's
    global generator from the clock: no two runs of such a cell were the same."""
    import cma

    plain = cma.fmin

    def fmin(*args: Any, options: dict[str, Any] | None = None, **kwargs: Any) -> Any:
        given = dict(options or {})
        if "seed" not in given:
            given["seed"] = next(seeds)
        return plain(*args, options=given, **kwargs)

    cma.fmin = fmin
    try:
        yield
    finally:
        cma.fmin = plain


@functools.cache
def _shared_cma_configs() -> tuple[Any, ...]:
    """The module-wide CMA-ES configurations of nevergrad (its registry's and those its
    optimizer module names, which its portfolios and chains hold)."""
    from nevergrad.optimization import optimizerlib

    found = {id(o): o for o in (*optimizerlib.registry.values(),
                                *vars(optimizerlib).values())
             if isinstance(o, optimizerlib.ParametrizedCMA)}
    return tuple(found.values())


class NevergradPeer:
    """NGOpt or OnePlusOne told ``-reward``, started at ``x0`` where there is one; told the
    function is noisy unless ``noisy`` is False."""

    def __init__(self, name: str, dim: int, seed: int, x0: list[float] | None,
                 budget: int, noisy: bool = True) -> None:
        self.failed = Worst()
        import nevergrad as ng

        # Cobyla runs in nevergrad's own thread. The calls' catch_warnings (_call) covers it
        # while one of them waits for it, as every tell now does; a warning from a thread
        # running outside any call (one the peer does not wait for, or one left over when
        # the peer is dropped) would reach stderr: held back process-wide
        warnings.filterwarnings("ignore", message=COBYLA_RESTART, category=UserWarning)

        self.noisy = noisy
        self.asked: Any = None
        # the next candidate, asked at the end of the tell before (see tell)
        self.next: Any = None
        # pycma's seeds (never 0: pycma reads 0 as "from the clock")
        seeds = np.random.RandomState(seed)
        self.seeds = iter(lambda: int(seeds.randint(1, 2**31 - 1)), None)
        # what numpy's global generator holds for this peer (see _call)
        self.global_state = np.random.RandomState(seed + 1).get_state()
        init = np.full(dim, 0.5) if x0 is None else np.asarray(x0, dtype=float)
        with self._call():   # a parameter and an optimizer draw from the global generator
            param = ng.p.Array(init=init, lower=0.0, upper=1.0)
            param.function.deterministic = not noisy
            param.random_state = np.random.RandomState(seed)
            self.opt = ng.optimizers.registry[name](parametrization=param, budget=budget,
                                                    num_workers=1)
            if x0 is not None:
                self.opt.suggest(init)

    @contextlib.contextmanager
    def _call(self) -> Iterator[None]:
        """Around every call into nevergrad: its warnings held back, the metamodel's shim
        (a noise-free NGOpt picks the metamodel; the noisy columns run unshimmed), the
        module-wide CMA-ES configurations kept, pycma seeded, and numpy's global generator
        this peer's own: nevergrad draws from it (a child parameter's generator, a
        metamodel's inner optimizers, pycma), so a run would depend on what the worker ran
        before. The recast optimizer's thread runs only inside these calls (:meth:`tell`),
        so the swap holds for it too."""
        from carlatune.bench.nevergrad_metamodel_shim import metamodel_float

        shim = contextlib.nullcontext() if self.noisy else metamodel_float()
        outer = np.random.get_state()
        np.random.set_state(self.global_state)
        try:
            with warnings.catch_warnings(), shim, _cma_configs_kept(), \
                    _pycma_seeded(self.seeds):
                warnings.simplefilter("ignore")
                yield
        finally:
            self.global_state = np.random.get_state()
            np.random.set_state(outer)

    def ask(self) -> list[float]:
        if self.next is None:
            with self._call():
                self.next = self.opt.ask()
        self.asked, self.next = self.next, None
        return [float(v) for v in self.asked.value]

    def picked(self) -> str:
        """The optimizer NGOpt picked for this problem and budget (else the peer's own)."""
        return str(getattr(self.opt, "optim", self.opt).name)

    def tell(self, x: list[float], reward: float | None) -> None:
        """Told, and the next candidate asked at once. An optimizer nevergrad recasts
        (Cobyla, pycma's fmin) runs in a thread of its own, which a tell only wakes: it
        computes its next point while this thread goes on (the trial, the next job of the
        worker, other code drawing from numpy's global generator), unless the next ask
        waits for it here. After the budget's last tell that ask is one beyond it, so that
        the thread ends (or waits) here too; it is never told, and a recommendation is of
        told points only. The metamodel's inner optimizers have threads of their own that
        this does not reach (docs/performance.md, "The grid")."""
        reward = self.failed.stand_in(reward)
        with self._call():
            self.opt.tell(self.asked, -reward)
            self.next = self.opt.ask()

    def recommend(self) -> list[float]:
        with self._call():
            return [float(v) for v in np.clip(self.opt.recommend().value, 0.0, 1.0)]


class Worst:
    """Neither library has a failed state: a failed trial (``None``) is told as the worst
    reward told so far, as pycma's peer does."""

    def __init__(self) -> None:
        self.worst: float | None = None

    def stand_in(self, reward: float | None) -> float:
        if reward is None:
            reward = 0.0 if self.worst is None else self.worst
        self.worst = reward if self.worst is None else min(self.worst, reward)
        return reward


class GPPeer:
    """scikit-optimize's ``Optimizer`` (GP, EI) in its cheap configuration (module doc)."""

    def __init__(self, dim: int, seed: int, x0: list[float] | None) -> None:
        self.failed = Worst()
        from skopt import Optimizer
        from skopt.space import Space
        from skopt.utils import cook_estimator

        from carlatune.bench.fast_gp import FastStdGP

        space = Space([(0.0, 1.0)] * dim)
        # the estimator skopt builds for "GP", built here to hold its kernel between refits
        cooked = cook_estimator("GP", space=space.dimensions, random_state=seed)
        gp = FastStdGP(**cooked.get_params(deep=False))
        self.opt = Optimizer(space.dimensions, base_estimator=gp, acq_func="EI",
                             acq_optimizer="sampling", n_initial_points=GP_INITIAL,
                             acq_optimizer_kwargs={"n_points": GP_POINTS},
                             model_queue_size=1, random_state=seed)
        self.first = None if x0 is None else [float(v) for v in x0]
        self.told = 0

    def ask(self) -> list[float]:
        if self.first is not None and self.told == 0:
            return list(self.first)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return [float(v) for v in self.opt.ask()]

    def tell(self, x: list[float], reward: float | None) -> None:
        from sklearn.base import clone

        reward = self.failed.stand_in(reward)
        from threadpoolctl import threadpool_limits

        est = self.opt.base_estimator_
        refit = self.told % GP_REFIT == 0 or not self.opt.models
        # between refits the GP keeps the last fitted kernel (noise level included) as is
        est.set_params(optimizer="fmin_l_bfgs_b" if refit else None)
        # one BLAS thread: the bench's worker processes are the parallelism, and threads
        # fighting over the cores made a fit several times slower
        with warnings.catch_warnings(), threadpool_limits(1):
            warnings.simplefilter("ignore")
            self.opt.tell([min(1.0, max(0.0, v)) for v in x], -reward)
        self.told += 1
        if refit and self.opt.models:
            model = self.opt.models[-1]
            # the next search starts from these hyperparameters: skopt's restarts from
            # random ones are left to the first fit
            est.set_params(kernel=_with_noise(clone(model.kernel_), model.noise_),
                           n_restarts_optimizer=0)

    def recommend(self) -> list[float]:
        xs = np.asarray(self.opt.Xi, dtype=float)
        if not self.opt.models:
            return [float(v) for v in xs[int(np.argmin(self.opt.yi))]]
        mean = self.opt.models[-1].predict(self.opt.space.transform(self.opt.Xi))
        return [float(v) for v in xs[int(np.argmin(mean))]]


def _with_noise(kernel: Any, noise: float | None) -> Any:
    """A fitted skopt kernel with its white-noise term put back (skopt zeroes it after a
    fit, for prediction), so that a fit without hyperparameter search keeps the noise."""
    from skopt.learning.gaussian_process.gpr import _param_for_white_kernel_in_Sum
    from skopt.learning.gaussian_process.kernels import WhiteKernel

    present, name = _param_for_white_kernel_in_Sum(kernel)
    if present and noise is not None:
        kernel.set_params(**{name: WhiteKernel(noise_level=max(noise, 1e-10))})
    return kernel


def make_peer(label: str, dim: int, seed: int, x0: list[float] | None,
              budget: int) -> NevergradPeer | GPPeer:
    if label == "GP-BO":
        return GPPeer(dim, seed, x0)
    if label in NOISE_FREE:
        return NevergradPeer(NOISE_FREE[label], dim, seed, x0, budget, noisy=False)
    return NevergradPeer(label, dim, seed, x0, budget)


__all__ = ["BUDGETED", "GP_POINTS", "GP_REFIT", "LABELS", "NOISE_FREE", "GPPeer",
           "NevergradPeer", "make_peer"]
