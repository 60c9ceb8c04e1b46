"""A CARLA for a trial budget: the default learner of profiles (kind ``carla-budget``).

One automaton per parameter, each a probability density over its range on a grid of
:data:`CELLS` equal cells (Howell's grid form: an ask is a search in a cumulative sum, a
tell one vector update); every agent is told the same reward. A trial reinforces each
agent's density around its action with a Gaussian bell (eq 2.7). Against the thesis's
CARLA+ six things differ, each an option:

- Warm start (thesis 8.2, ``warm_start``, ``warm_mass``, ``warm_width``): the density
  starts as the uniform plus a bell of mass ``warm_mass`` at the loop's baseline
  (known-good) value, so the first trials are spent near a controller that works. With
  ``warm_together`` one coin per trial, shared by the agents, decides whether every
  parameter is drawn from its warm bell's part of its density or every one from the rest
  (agent ``i`` takes its bell's part when the coin is below that part's share of its
  density). Each agent's density and draws are distributed as without it; only where the
  parameters meet changes: independent coins pair one gain's baseline value with random
  values of the others, which is neither the working controller nor an even exploration.
- Reward-penalty (8.2, ``penalty``): the standardized reward ``z`` is used with its sign,
  ``s = clip(z / 2, -1, 1)``. A better-than-average action adds a bell of mass ``alpha s``;
  a worse one multiplies the density by ``1 - min(0.9, alpha |s|) B``, B the bell of height
  1 at the action, so the density stays positive without a floor. Off, the update is
  CARLA+'s ``max(0, 1/2 + z/2)`` reinforcement.
- A spreading rate tied to the budget (``spread``, ``spread_end``, ``settle``): lambda
  decays geometrically from ``spread`` to ``spread_end`` over the first ``settle`` part of
  the loop's trial budget (the ``trials`` hint) and stays there. A bell keeps its mass as it
  narrows (as eq 5.6's delta does), so the narrowing bells concentrate the policy.
  ``spread_end`` equal to ``spread`` keeps lambda fixed.
- Standardization from the second trial (``horizon``): rewards are z-scored over an
  expanding window of at most ``horizon`` rewards (Alg 5.3 waits for a full window, which
  costs ``horizon`` trials of a short budget). With ``clip_outliers`` the window's rewards
  further than that many robust standard deviations (1.4826 times the median absolute
  deviation) from its median are clipped there before its mean and standard deviation are
  taken: one catastrophic trial no longer makes the next ``horizon`` trials all look
  better than average; the outlier itself is still scored against the clipped statistics.
- Model draws (``model_share``): a share of the asks is proposed by a local quadratic fit
  of the rewards told so far around the densities' modes (:mod:`carlatune.learners.
  localmodel`): the step to the fitted maximum (along the fitted gradient where the fit
  has none), at most :data:`MODEL_RADIUS` spreading rates long, plus a Gaussian of the
  spreading rate's width. The draw is told and reinforces the densities like any other, so
  the modes move to where the model's draws pay. Where the fit explains less than half of
  its neighbours' spread (a noisy reward), or before there are enough trials for it, the
  draw is the densities' own. The policy stays the densities: the model only chooses where
  to look.
- A search from the baseline first (``local_start``): until the model has its trials
  (:func:`~carlatune.learners.localmodel.neighbours_needed`: 18 in 2-D, 30 in 3-D), the
  asks come from a trust-region search (:mod:`carlatune.learners.localsearch`): the
  baseline, a step along each coordinate, then steps up a linear fit's slope, halved when
  one does not beat the best trial, with a poll of the coordinates after two such steps in
  a row. A draw of the densities' uniform part costs a random
  controller; these draws stay near the working one, or move from it as fast as the
  reward rises. They are told and reinforce the densities like any other. When the
  search's part ends, its best trial is the known-good controller, and the warm-start
  bell moves there (what is left of the baseline's bell goes, a bell of ``warm_mass`` and
  ``warm_width`` at the search's best takes its share): each agent's density alone already
  holds the search's trials, but drawn independently they pair one parameter's good value
  with another's random one, where the shared coin draws the search's best together. A
  loop without a baseline (the test functions) has no search.

A failed trial (:meth:`BudgetCARLA.tell_failed`) has no reward: it does not enter the
standardization window, and its action gets the strongest penalty a trial can get
(``s = -1``); without ``penalty`` nothing. The recommendation is each density's mode; while
every density is still nearly flat (peak below 1.5 times the uniform's) the best trial so
far, and the baseline before any trial. The measurements behind each choice are in
docs/performance.md ("Peers").
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from carlatune.errors import UsageError
from carlatune.learners.automaton import Window
from carlatune.learners.base import Bounds, Candidate
from carlatune.learners.box import BoxLearner
from carlatune.learners.carla import FLAT_PEAK
from carlatune.learners.localmodel import neighbours_needed, quadratic_step
from carlatune.learners.localsearch import TrustRegion
from carlatune.learners.options import (
    Option,
    boolean,
    count,
    optional,
    positive,
    unit_open,
)
from carlatune.learners.pending import check_reward, check_told

_KEEP = 1000       # trials remembered for the recommendation's evidence
#: cells of each density: fine enough for a ``spread_end`` of 0.002 (a bell about two
#: cells wide), coarse enough that an ask and a tell cost tens of microseconds
CELLS = 512
#: the trial budget the schedule spans for a learner built without the loop's ``trials``
#: hint (a learner used outside the tuner)
DEFAULT_BUDGET = 300

BUDGET_OPTIONS: dict[str, Option] = {
    "alpha": Option(0.8, lambda v: positive(v) and v < 2, "a float in (0, 2)",
                    "learning rate: a bell's mass share per unit of reward"),
    "spread": Option(0.2, positive, "a positive float",
                     "initial spreading rate, a fraction of the range"),
    "spread_end": Option(0.005, positive, "a positive float",
                         "spreading rate once settled (equal to spread: fixed)"),
    "settle": Option(0.25, lambda v: positive(v) and v <= 1, "a float in (0, 1]",
                     "fraction of the budget after which the spreading rate is spread_end"),
    "penalty": Option(True, boolean, "true or false",
                      "reward-penalty update: worse-than-average actions lose density"),
    "warm_start": Option(True, boolean, "true or false",
                         "start with a bell at the loop's baseline values"),
    "warm_mass": Option(0.5, unit_open, "a float in (0, 1)",
                        "share of the initial density in the warm-start bell"),
    "warm_width": Option(0.05, positive, "a positive float",
                         "width of the warm-start bell, a fraction of the range"),
    "warm_together": Option(True, boolean, "true or false",
                            "the agents draw from their warm-start bells together (one coin)"),
    "horizon": Option(20, count(2), "an integer >= 2", "rewards kept to standardize"),
    "clip_outliers": Option(3.5, optional(positive), "null or a positive float",
                            "robust standard deviations from the window's median beyond "
                            "which its rewards are clipped for the standardization"),
    "model_share": Option(0.7, lambda v: isinstance(v, (int, float)) and
                          not isinstance(v, bool) and 0 <= v <= 1, "a float in [0, 1]",
                          "share of the draws proposed by a local quadratic model of the "
                          "rewards around the densities' modes (0: none)"),
    "local_start": Option(True, boolean, "true or false",
                          "until the model has its trials, a trust-region search from the "
                          "baseline proposes the draws (a loop without a baseline: none)"),
}
#: a model draw's step limit, in spreading rates (the current lambda)
MODEL_RADIUS = 5.0


def _bell(centres: NDArray[np.float64], at: float, width: float) -> NDArray[np.float64]:
    return np.asarray(np.exp(-0.5 * ((centres - at) / width) ** 2))


def _trials_hint(kind: str, value: Any) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise UsageError(f"{kind}: the trials hint must be an integer >= 1, got {value!r}")
    return value


class BudgetCARLA(BoxLearner):
    """Independent CARLAs on grids, warm-started, with reward-penalty and a budget schedule."""

    kind: ClassVar[str] = "carla-budget"
    OPTIONS: ClassVar[dict[str, Option]] = BUDGET_OPTIONS
    uses_hints: ClassVar[bool] = True

    def __init__(self, bounds: Bounds, *, seed: int | None = None,
                 hints: Mapping[str, Any] | None = None, **options: Any) -> None:
        super().__init__(bounds, seed=seed, **options)
        hints = hints or {}
        #: the loop's trial budget, which the schedule spans (None: DEFAULT_BUDGET)
        self.budget = _trials_hint(self.kind, hints.get("trials"))
        #: the loop's baseline values, by name (None: no warm start)
        self.baseline = self._baseline_hint(hints.get("baseline"))
        self.centres = (np.arange(CELLS) + 0.5) / CELLS
        self.dens: list[NDArray[np.float64]] = []
        # the warm-start bell's part of each density (zeros where there is none)
        self.warm: list[NDArray[np.float64]] = []
        for i in range(len(self.space)):
            f, w = self._initial(i)
            self.dens.append(f)
            self.warm.append(w)
        self.rewards = Window(self.options["horizon"])
        self.seen: list[tuple[list[float], float]] = []
        # the actions of failed trials, which the model fits as the worst reward told
        self.failed: list[list[float]] = []
        self.local: TrustRegion | None = None
        if self.options["local_start"] and self.baseline:
            self.local = TrustRegion([
                self.space.to_unit(i, self.baseline[n]) if n in self.baseline else 0.5
                for i, n in enumerate(self.space.names)])
        self.pending_local = False
        #: whether the search's part is over and its best trial holds the warm bell
        self.handed = False

    def check_options(self, given: Mapping[str, Any]) -> dict[str, Any]:
        out = super().check_options(given)
        if out["spread_end"] > out["spread"]:
            raise UsageError(f"{self.kind}: option 'spread_end' ({out['spread_end']}) must "
                             f"not exceed 'spread' ({out['spread']})")
        return out

    def _baseline_hint(self, given: Any) -> dict[str, float] | None:
        if given is None:
            return None
        if not isinstance(given, Mapping):
            raise UsageError(f"{self.kind}: the baseline hint must be a mapping name -> "
                             f"value, got {given!r}")
        base: dict[str, float] = {}
        for k, v in given.items():
            if k not in self.space.names:
                continue
            try:
                base[str(k)] = float(v)
            except (TypeError, ValueError):
                raise UsageError(f"{self.kind}: baseline of {k!r} must be a number, "
                                 f"got {v!r}") from None
        return base

    def _initial(self, i: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Parameter ``i``'s initial density (mean 1) and its warm-start bell's part."""
        base = self.baseline
        name = self.space.names[i]
        if self.options["warm_start"] and base is not None and name in base:
            b = min(1.0, max(0.0, self.space.to_unit(i, float(base[name]))))
            return self._with_warm_bell(np.ones(CELLS), b)
        return np.ones(CELLS), np.zeros(CELLS)

    def _with_warm_bell(self, rest: NDArray[np.float64], at: float
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """A density (mean 1) of ``1 - warm_mass`` of ``rest`` and ``warm_mass`` in a bell of
        ``warm_width`` at ``at``, and that bell's part."""
        m = self.options["warm_mass"]
        bell = _bell(self.centres, at, self.options["warm_width"])
        warm = m * bell / bell.mean()
        f = (1.0 - m) * rest / rest.mean() + warm
        norm = f.mean()
        return np.asarray(f / norm), np.asarray(warm / norm)

    def _hand_over(self) -> None:
        """The warm-start bell moves from the baseline to the search's best trial: each
        warm parameter's density becomes ``1 - warm_mass`` of what the trials made of it
        (the baseline's bell, as they left it, taken out) plus ``warm_mass`` in a bell at the
        search's best value."""
        assert self.local is not None
        for i, at in enumerate(self.local.centre):
            if self.warm[i].any():
                rest = np.maximum(self.dens[i] - self.warm[i], 0.0)
                self.dens[i], self.warm[i] = self._with_warm_bell(rest, at)

    # -- schedule --------------------------------------------------------------------------

    def horizon_trials(self) -> int:
        return self.budget or DEFAULT_BUDGET

    def spread_now(self) -> float:
        """The spreading rate of this trial: from ``spread`` at the first trial to
        ``spread_end`` after ``settle`` of the budget, geometrically, then ``spread_end``."""
        lam0, lam1 = self.options["spread"], self.options["spread_end"]
        span = self.options["settle"] * self.horizon_trials() - 1
        frac = min(1.0, self.trials / max(1.0, span))
        return float(lam0 * (lam1 / lam0) ** frac)

    # -- protocol --------------------------------------------------------------------------

    def _together(self) -> bool:
        # one agent's coin is its own mixture draw: the same distribution, so it is left to
        # the plain draw (and a one-parameter run draws what it would without the option)
        return bool(self.options["warm_together"]) and \
            sum(bool(w.any()) for w in self.warm) >= 2

    def _model_draw(self) -> list[float] | None:
        """A draw proposed by the local model (:mod:`carlatune.learners.localmodel`): its
        step from the densities' modes, plus a Gaussian of the spreading rate's width;
        None where the model proposes nothing."""
        lam = self.spread_now()
        mode = [float(self.centres[int(np.argmax(f))]) for f in self.dens]
        if not self.seen:
            return None
        # a failed trial is the worst outcome: fitted as the worst reward told, it turns the
        # fit away from where trials fail (or spoils it, and the densities decide)
        worst = min(r for _, r in self.seen)
        step = quadratic_step([x for x, _ in self.seen] + self.failed,
                              [r for _, r in self.seen] + [worst] * len(self.failed), mode,
                              MODEL_RADIUS * lam)
        if step is None:
            return None
        x = np.asarray(mode) + step + lam * self.rng.standard_normal(len(mode))
        return [float(v) for v in np.clip(x, 0.0, 1.0)]

    def _local_phase(self) -> bool:
        return self.local is not None and \
            len(self.seen) + len(self.failed) < neighbours_needed(len(self.space))

    def _propose(self, unit: list[float]) -> None:
        self.pending_unit = unit
        self.pending = {n: self.space.from_unit(i, x)
                        for i, (n, x) in enumerate(zip(self.space.names, unit, strict=True))}

    def ask(self) -> Candidate:
        share = self.options["model_share"]
        if self.pending is None and self._local_phase():
            assert self.local is not None
            self._propose(self.local.propose())
            self.pending_local = True
        if self.pending is None and share > 0 and self.rng.random() < share:
            model = self._model_draw()
            if model is not None:
                self._propose(model)
        if self.pending is None:
            # the shared coin (drawn only where two or more agents have a warm bell, so that
            # any other run draws exactly what it would without the option)
            coin = self.rng.random() if self._together() else None
            unit = []
            for f, w in zip(self.dens, self.warm, strict=True):
                if coin is not None:
                    f = w if coin * f.sum() < w.sum() else np.maximum(f - w, 0.0)
                cum = np.cumsum(f)
                cell = int(np.searchsorted(cum, self.rng.random() * cum[-1], side="right"))
                unit.append((min(cell, CELLS - 1) + self.rng.random()) / CELLS)
            self._propose(unit)
        assert self.pending is not None
        return dict(self.pending)

    def signal(self, reward: float) -> float | None:
        """The reinforcement in [-1, 1] (penalty) or [0, 1]: None before two rewards."""
        self.rewards.push(reward)
        if len(self.rewards) < 2:
            return None
        mean, sd = self._standard()
        if sd <= 1e-12 * max(1.0, abs(mean)):
            return 0.0 if self.options["penalty"] else 0.5
        z = (reward - mean) / sd
        if self.options["penalty"]:
            return max(-1.0, min(1.0, z / 2.0))
        return max(0.0, min(1.0, 0.5 + z / 2.0))

    def _standard(self) -> tuple[float, float]:
        """The window's mean and standard deviation, its outliers clipped (``clip_outliers``;
        the 3.5 of Iglewicz and Hoaglin's modified z-score rule)."""
        k = self.options["clip_outliers"]
        if k is None:
            return self.rewards.mean(), self.rewards.std()
        xs = np.asarray(self.rewards.values, dtype=float)
        med = float(np.median(xs))
        mad = 1.4826 * float(np.median(np.abs(xs - med)))
        if mad > 0.0:
            xs = np.clip(xs, med - k * mad, med + k * mad)
        return float(xs.mean()), float(xs.std())

    def _reinforce(self, s: float) -> None:
        """Every agent's density updated with the reinforcement ``s`` at its pending action."""
        assert self.pending_unit is not None
        lam = self.spread_now()
        alpha = self.options["alpha"]
        for i, x in enumerate(self.pending_unit):
            bell = _bell(self.centres, x, lam)
            f, w = self.dens[i], self.warm[i]
            if s > 0:
                # a bell of mass alpha*s, whatever its width (eq 5.6's delta)
                f = f + alpha * s * bell / bell.mean()
            else:
                cut = 1.0 - min(0.9, alpha * -s) * bell
                f, w = f * cut, w * cut
            norm = f.mean()
            self.dens[i] = np.asarray(f / norm)
            self.warm[i] = np.asarray(w / norm)

    def _done(self, reward: float | None) -> None:
        if self.pending_local:
            assert self.local is not None and self.pending_unit is not None
            self.local.told(self.pending_unit, reward)
        self.pending_local = False
        self.pending = None
        self.pending_unit = None
        self.trials += 1
        if self.local is not None and not self.handed and not self._local_phase():
            self.handed = True
            self._hand_over()

    def tell(self, candidate: Mapping[str, float], reward: float) -> None:
        value = check_reward(self.kind, reward)
        check_told(self.kind, self.pending, candidate)
        assert self.pending_unit is not None
        s = self.signal(value)
        if s is not None and s != 0.0:
            self._reinforce(s)
        self.seen.append((list(self.pending_unit), value))
        if len(self.seen) > _KEEP:
            del self.seen[0]
        self._done(value)

    def tell_failed(self, candidate: Mapping[str, float]) -> None:
        """A trial without a reward: the standardization window does not see it (it has no
        number to offer), and with ``penalty`` its action gets the strongest penalty a
        trial can get (``s = -1``); it is never the best trial. It takes its place in the
        budget's schedule like any other trial."""
        check_told(self.kind, self.pending, candidate)
        assert self.pending_unit is not None
        if self.options["penalty"]:
            self._reinforce(-1.0)
        self.failed.append(list(self.pending_unit))
        if len(self.failed) > _KEEP:
            del self.failed[0]
        self._done(None)

    # -- recommendation --------------------------------------------------------------------

    def _flat(self) -> bool:
        return all(float(f.max()) < FLAT_PEAK for f in self.dens)

    def _recommend_unit(self) -> list[float]:
        mode = [float(self.centres[int(np.argmax(f))]) for f in self.dens]
        if self.seen and self._flat():
            return max(self.seen, key=lambda t: t[1])[0]
        return mode

    def recommend(self) -> Candidate:
        """Each density's mode; the best trial while they are all nearly flat; the baseline
        before any trial has a reward."""
        if not self.seen and self.baseline is not None and \
                all(n in self.baseline for n in self.space.names):
            return {n: self.baseline[n] for n in self.space.names}
        unit = self._recommend_unit()
        return {n: self.space.from_unit(i, x)
                for i, (n, x) in enumerate(zip(self.space.names, unit, strict=True))}

    def convergence(self) -> float:
        """How far the schedule has run, as the least concentrated parameter's
        1 - sqrt(12) sigma of its density (eq 5.23 applied to the policy)."""
        out = 1.0
        for f in self.dens:
            w = f / f.sum()
            m = float(np.dot(w, self.centres))
            sd = math.sqrt(float(np.dot(w, (self.centres - m) ** 2)))
            out = min(out, max(0.0, 1.0 - math.sqrt(12.0) * sd))
        return out

    def param_bounds(self) -> dict[str, tuple[float, float]]:
        return self.space.bounds()

    def density(self, name: str, x: NDArray[np.float64]) -> NDArray[np.float64]:
        i = self.space.index(name)
        unit = (np.asarray(x, dtype=float) - self.space.lows[i]) / self.space.span(i)
        idx = np.clip((unit * CELLS).astype(int), 0, CELLS - 1)
        inside = (unit >= 0.0) & (unit <= 1.0)
        return np.asarray(np.where(inside, self.dens[i][idx], 0.0) / self.space.span(i))

    # -- state -----------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return self.common_state(hints={"trials": self.budget, "baseline": self.baseline},
                                 densities=[f.tolist() for f in self.dens],
                                 warm=[w.tolist() for w in self.warm],
                                 rewards=self.rewards.state_dict(),
                                 seen=[[list(x), r] for x, r in self.seen],
                                 failed=[list(x) for x in self.failed],
                                 local=None if self.local is None
                                 else self.local.state_dict(),
                                 pending_local=self.pending_local,
                                 handed=self.handed)

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> BudgetCARLA:
        if "model_share" not in state["options"]:
            # a checkpoint of a learner without model draws carries on without them, draw
            # for draw as it would have
            state = {**state, "options": {**state["options"], "model_share": 0.0}}
        if "local_start" not in state["options"]:
            # likewise a checkpoint from before the search from the baseline
            state = {**state, "options": {**state["options"], "local_start": False}}
        learner = cls.restore_common(state, hints=state["hints"])
        learner.dens = [np.asarray(f, dtype=float) for f in state["densities"]]
        learner.warm = [np.asarray(w, dtype=float) for w in state["warm"]]
        learner.rewards = Window.from_state(state["rewards"])
        learner.seen = [([float(v) for v in x], float(r)) for x, r in state["seen"]]
        learner.failed = [[float(v) for v in x] for x in state.get("failed", [])]
        local = state.get("local")
        learner.local = None if local is None else TrustRegion.from_state(local)
        learner.pending_local = bool(state.get("pending_local", False))
        # a checkpoint from before the hand-over goes on without one, draw for draw
        learner.handed = bool(state.get("handed", True))
        return learner
