"""A CARLA for a trial budget: the default learner of profiles (kind ``carla-budget``).

Each parameter still has its own automaton, a probability density over its range that
every trial reinforces around the action with a Gaussian bell (eq 2.7), all agents told
the same reward; there is no model of the reward. What changes against the thesis's CARLA+
(each idea is an option, measured by ``carlatune bench peers``, docs/performance.md):

- ``warm_start`` (thesis 8.2, future work): the density starts as the uniform plus a bell
  of mass ``warm_mass`` and width ``warm_width`` at the loop's baseline (known-good) value,
  so the first trials are spent near a controller that works. With ``warm_together`` the
  agents draw from their warm bells together: the bell is kept as a part of each density
  (every update scales it as it scales the density), and one coin, shared by the agents,
  decides each trial whether every parameter is drawn from its bell's part or every one
  from the rest (agent ``i`` takes its bell's part when the coin is below that part's share
  of its density). Each agent's density and draws are distributed exactly as without it;
  only where the parameters meet changes: independent coins would pair the baseline's value
  of one gain with a random value of another (a derivative gain of 0 with a large
  proportional gain), which is neither near the working controller nor an even
  exploration.
- ``penalty`` (reward-penalty, 8.2): the standardized reward ``z`` is used with its sign,
  ``s = clip(z / 2, -1, 1)``. A better-than-average action adds a bell of mass
  ``alpha s`` (as CARLA); a worse one multiplies the density by ``1 - alpha |s| B``, B the
  bell of height 1 at the action, so the density stays positive without a floor. Off, the
  update is CARLA+'s ``max(0, 1/2 + z/2)`` reinforcement.
- ``schedule``: the spreading rate decays geometrically from ``spread`` to ``spread_end``
  over the first ``settle`` part of the trial budget (the loop's ``trials`` hint, else
  ``budget``) and stays there. A bell's mass does not shrink with its width (as eq 5.6's
  delta keeps it), so the narrowing bells concentrate the policy. Off, lambda stays fixed.
- ``alpha_end`` (off: null): the learning rate moves geometrically from ``alpha`` at the
  first trial to ``alpha_end`` at the budget's last, the issue's learning-rate schedule.
  Measured and not made the default: rising to 1.6 bought a few per cent of regret on the
  test functions and nothing on the machines (docs/performance.md, "Peers").
- ``recommend="mode"``: the density's most probable action per parameter; the other
  :data:`RULES` (its mean, its smoothed mode, the mean of its core, the mode or median of
  where the recent trials went) are for comparison: none changes what is asked, and on
  ``carlatune bench peers --rules`` none beat the mode by more than the seeds' scatter.
  While every density is still nearly flat (peak below 1.5 times the uniform's) the best
  trial so far is recommended, and the baseline before any trial. ``check`` (off by
  default: on the benchmark it cost final regret under noise) also recommends the best
  trial when the trials near the mode scored worse than it by more than twice the recent
  reward spread.

Rewards are standardized from the second trial on over an expanding window of at most
``horizon`` rewards (Alg 5.3 waits for a full window, which costs ``horizon`` trials of a
short budget). With ``clip_outliers`` the window's rewards further than that many robust
standard deviations (1.4826 times the median absolute deviation) from its median are
clipped there before its mean and standard deviation are taken: one catastrophic trial (a
lost turn, an oscillating loop, a failed trial's penalty) no longer makes every other trial
of the next ``horizon`` look better than average and squeezes their differences to
nothing; the outlier itself is still scored against the clipped statistics, so it is
penalized in full. The density lives on ``cells`` equal cells per parameter (Howell's grid
form): an ask is a search in a cumulative sum, a tell one vector update, both O(cells).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d

from carlatune.errors import UsageError
from carlatune.learners.automaton import Window
from carlatune.learners.base import Bounds, Candidate
from carlatune.learners.box import BoxLearner
from carlatune.learners.carla import FLAT_PEAK
from carlatune.learners.options import (
    Option,
    boolean,
    count,
    one_of,
    optional,
    positive,
    resolve,
    unit_open,
)
from carlatune.learners.pending import check_reward, check_told

_KEEP = 1000       # trials remembered for the recommendation's evidence
#: recommendation rules (``recommend``), each a function of the densities, the trials and
#: the spreading rate only: none changes what the automaton asks
RULES = ("mode", "mean", "smooth", "core-mean", "recent", "recent-median")
RECENT = 0.1       # share of the trials the "recent" rules look at (at least 10)
RECENT_MASS = 0.8  # share of those trials the "recent" interval holds

BUDGET_OPTIONS: dict[str, Option] = {
    "alpha": Option(0.8, lambda v: positive(v) and v < 2, "a float in (0, 2)",
                    "learning rate: a bell's mass share per unit of reward"),
    "alpha_end": Option(None, optional(lambda v: positive(v) and v < 2),
                        "null or a float in (0, 2)",
                        "learning rate at the end of the budget (null: alpha throughout)"),
    "spread": Option(0.2, positive, "a positive float",
                     "initial spreading rate, a fraction of the range"),
    "spread_end": Option(0.005, positive, "a positive float",
                         "spreading rate at the end of the budget (schedule)"),
    "schedule": Option(True, boolean, "true or false",
                       "decay the spreading rate over the trial budget"),
    "settle": Option(0.25, lambda v: positive(v) and v <= 1, "a float in (0, 1]",
                     "fraction of the budget after which the spreading rate is spread_end"),
    "budget": Option(300, count(1), "an integer >= 1",
                     "trials the schedule spans when the loop gives no budget"),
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
    "recommend": Option("mode", one_of(*RULES), " or ".join(repr(r) for r in RULES),
                        "what recommend() reads off the density"),
    "check": Option(False, boolean, "true or false",
                    "recommend the best trial instead of the mode when the trials say the "
                    "mode is worse"),
    "cells": Option(512, count(16), "an integer >= 16", "cells of each density"),
    "trials": Option(None, optional(count(1)), "null or an integer >= 1",
                     "the loop's trial budget (set from its hints)"),
    "baseline": Option(None, optional(lambda v: isinstance(v, Mapping)),
                       "null or a mapping name -> value",
                       "the loop's baseline values (set from its hints)"),
}


def _bell(centres: NDArray[np.float64], at: float, width: float) -> NDArray[np.float64]:
    return np.asarray(np.exp(-0.5 * ((centres - at) / width) ** 2))


def _sd(f: NDArray[np.float64], centres: NDArray[np.float64]) -> float:
    w = f / f.sum()
    m = float(np.dot(w, centres))
    return math.sqrt(float(np.dot(w, (centres - m) ** 2)))


def _shortest_interval(xs: NDArray[np.float64], share: float) -> tuple[float, float]:
    """The shortest interval holding ``share`` of the values ``xs``."""
    v = np.sort(xs)
    k = max(1, math.ceil(share * len(v)))
    widths = v[k - 1:] - v[:len(v) - k + 1]
    j = int(np.argmin(widths))
    return float(v[j]), float(v[j + k - 1])


class BudgetCARLA(BoxLearner):
    """Independent CARLAs on grids, warm-started, with reward-penalty and a budget schedule."""

    kind: ClassVar[str] = "carla-budget"
    OPTIONS: ClassVar[dict[str, Option]] = BUDGET_OPTIONS
    uses_hints: ClassVar[bool] = True

    def __init__(self, bounds: Bounds, *, seed: int | None = None,
                 hints: Mapping[str, Any] | None = None, **options: Any) -> None:
        given = dict(options)
        for key in ("trials", "baseline"):
            if hints and hints.get(key) is not None and given.get(key) is None:
                given[key] = hints[key]
        super().__init__(bounds, seed=seed, **given)
        cells = self.options["cells"]
        self.centres = (np.arange(cells) + 0.5) / cells
        self.dens: list[NDArray[np.float64]] = []
        # the warm-start bell's part of each density (zeros where there is none)
        self.warm: list[NDArray[np.float64]] = []
        for i in range(len(self.space)):
            f, w = self._initial(i)
            self.dens.append(f)
            self.warm.append(w)
        self.rewards = Window(self.options["horizon"])
        self.seen: list[tuple[list[float], float]] = []

    def check_options(self, given: Mapping[str, Any]) -> dict[str, Any]:
        given = dict(given)
        if isinstance(given.get("baseline"), Mapping):
            base: dict[str, float] = {}
            for k, v in given["baseline"].items():
                if k not in self.space.names:
                    continue
                try:
                    base[str(k)] = float(v)
                except (TypeError, ValueError):
                    raise UsageError(f"{self.kind}: baseline of {k!r} must be a number, "
                                     f"got {v!r}") from None
            given["baseline"] = base
        out = resolve(self.kind, self.OPTIONS, given)
        if out["spread_end"] > out["spread"]:
            raise UsageError(f"{self.kind}: option 'spread_end' ({out['spread_end']}) must "
                             f"not exceed 'spread' ({out['spread']})")
        return out

    def _initial(self, i: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Parameter ``i``'s initial density (mean 1) and its warm-start bell's part."""
        cells = self.options["cells"]
        f, warm = np.ones(cells), np.zeros(cells)
        base = self.options["baseline"]
        name = self.space.names[i]
        if self.options["warm_start"] and base is not None and name in base:
            b = min(1.0, max(0.0, self.space.to_unit(i, float(base[name]))))
            bell = _bell(self.centres, b, self.options["warm_width"])
            m = self.options["warm_mass"]
            warm = m * bell / bell.mean()
            f = (1.0 - m) * f / f.mean() + warm
        norm = f.mean()
        return np.asarray(f / norm), np.asarray(warm / norm)

    # -- schedule --------------------------------------------------------------------------

    def horizon_trials(self) -> int:
        return int(self.options["trials"] or self.options["budget"])

    def _geometric(self, start: float, end: float, span: float) -> float:
        """From ``start`` at the first trial to ``end`` after ``span`` more, geometrically,
        and ``end`` from then on: the one shape of both schedules."""
        frac = min(1.0, self.trials / max(1.0, span))
        return float(start * (end / start) ** frac)

    def spread_now(self) -> float:
        lam0, lam1 = self.options["spread"], self.options["spread_end"]
        if not self.options["schedule"]:
            return float(lam0)
        return self._geometric(lam0, lam1, self.options["settle"] * self.horizon_trials() - 1)

    def alpha_now(self) -> float:
        """The learning rate of this trial: ``alpha``, or with ``alpha_end`` geometric from
        ``alpha`` at the first trial to ``alpha_end`` at the budget's last."""
        a0, a1 = self.options["alpha"], self.options["alpha_end"]
        if a1 is None:
            return float(a0)
        return self._geometric(a0, a1, self.horizon_trials() - 1)

    # -- protocol --------------------------------------------------------------------------

    def _together(self) -> bool:
        # one agent's coin is its own mixture draw: the same distribution, so it is left to
        # the plain draw (and a one-parameter run draws what it did before the option)
        return bool(self.options["warm_together"]) and \
            sum(bool(w.any()) for w in self.warm) >= 2

    def ask(self) -> Candidate:
        if self.pending is None:
            cells = self.options["cells"]
            # the shared coin (drawn only where two or more agents have a warm bell, so that
            # any other run draws exactly what it did before the option)
            coin = self.rng.random() if self._together() else None
            unit = []
            for f, w in zip(self.dens, self.warm, strict=True):
                if coin is not None:
                    f = w if coin * f.sum() < w.sum() else np.maximum(f - w, 0.0)
                cum = np.cumsum(f)
                cell = int(np.searchsorted(cum, self.rng.random() * cum[-1], side="right"))
                unit.append((min(cell, cells - 1) + self.rng.random()) / cells)
            self.pending_unit = unit
            self.pending = {n: self.space.from_unit(i, x)
                            for i, (n, x) in enumerate(zip(self.space.names, unit, strict=True))}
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

    def tell(self, candidate: Mapping[str, float], reward: float) -> None:
        value = check_reward(self.kind, reward)
        check_told(self.kind, self.pending, candidate)
        assert self.pending_unit is not None
        s = self.signal(value)
        if s is not None and s != 0.0:
            lam = self.spread_now()
            alpha = self.alpha_now()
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
        self.seen.append((list(self.pending_unit), value))
        if len(self.seen) > _KEEP:
            del self.seen[0]
        self.pending = None
        self.pending_unit = None
        self.trials += 1

    # -- recommendation --------------------------------------------------------------------

    def _flat(self) -> bool:
        return all(float(f.max()) < FLAT_PEAK for f in self.dens)

    def _recent(self, i: int) -> NDArray[np.float64]:
        n = max(10, int(RECENT * len(self.seen)))
        return np.asarray([x[i] for x, _ in self.seen[-n:]], dtype=float)

    def _read(self, i: int, rule: str) -> float:
        """Parameter ``i``'s recommended unit value under ``rule``."""
        f, c = self.dens[i], self.centres
        if rule == "mean":
            return float(np.dot(f, c) / f.sum())
        if rule == "smooth":
            # the mode of the density seen through a bell of the current spreading width:
            # one lucky narrow bell no longer wins alone (reflected at the bounds, so that
            # smoothing does not pull a mode off an edge)
            sm = gaussian_filter1d(f, max(1.0, self.spread_now() * len(c)), mode="reflect")
            return float(c[int(np.argmax(sm))])
        mode = float(c[int(np.argmax(f))])
        if rule == "core-mean":
            # the mean of the density within one of its standard deviations of the mode
            near = np.abs(c - mode) <= max(_sd(f, c), 1.0 / len(c))
            return float(np.dot(f[near], c[near]) / f[near].sum())
        if rule in ("recent", "recent-median") and self.seen:
            xs = self._recent(i)
            if rule == "recent-median":
                return float(np.median(xs))
            lo, hi = _shortest_interval(xs, RECENT_MASS)
            inside = (c >= lo - 0.5 / len(c)) & (c <= hi + 0.5 / len(c))
            if inside.any():
                return float(c[inside][int(np.argmax(f[inside]))])
        return mode

    def _mode_unit(self, rule: str | None = None) -> list[float]:
        rule = rule or self.options["recommend"]
        return [self._read(i, rule) for i in range(len(self.dens))]

    def _recommend_unit(self, rule: str | None = None) -> list[float]:
        mode = self._mode_unit(rule)
        if not self.seen:
            return mode
        best_x, best_r = max(self.seen, key=lambda t: t[1])
        if self._flat():
            return best_x
        if not self.options["check"]:
            return mode
        lam = max(self.spread_now(), 1.0 / self.options["cells"])
        near = [r for x, r in self.seen
                if all(abs(a - b) <= lam for a, b in zip(x, mode, strict=True))]
        spread = self.rewards.std() if len(self.rewards) >= 2 else 0.0
        if not near or float(np.mean(near)) < best_r - 2.0 * spread:
            return best_x
        return mode

    def recommend(self) -> Candidate:
        """The density's mode (or what ``recommend`` names), unless the measured trials say
        it is worse."""
        return self.recommend_by(self.options["recommend"])

    def recommend_by(self, rule: str) -> Candidate:
        """The recommendation under ``rule`` (one of :data:`RULES`), whatever the option: a
        benchmark reads every rule off one run."""
        if rule not in RULES:
            raise UsageError(f"{self.kind}: no recommendation rule {rule!r}; known: "
                             f"{', '.join(RULES)}")
        if not self.seen and self.options["baseline"] is not None and \
                all(n in self.options["baseline"] for n in self.space.names):
            return {n: float(self.options["baseline"][n]) for n in self.space.names}
        unit = self._recommend_unit(rule)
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
        cells = self.options["cells"]
        idx = np.clip((unit * cells).astype(int), 0, cells - 1)
        inside = (unit >= 0.0) & (unit <= 1.0)
        return np.asarray(np.where(inside, self.dens[i][idx], 0.0) / self.space.span(i))

    # -- state -----------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return self.common_state(densities=[f.tolist() for f in self.dens],
                                 warm=[w.tolist() for w in self.warm],
                                 rewards=self.rewards.state_dict(),
                                 seen=[[list(x), r] for x, r in self.seen])

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> BudgetCARLA:
        learner = cls.restore_common(state)
        learner.dens = [np.asarray(f, dtype=float) for f in state["densities"]]
        # a state saved before the warm part was kept goes on with independent draws
        learner.warm = [np.asarray(w, dtype=float) for w in state["warm"]] if "warm" in state \
            else [np.zeros_like(f) for f in learner.dens]
        learner.rewards = Window.from_state(state["rewards"])
        learner.seen = [([float(v) for v in x], float(r)) for x, r in state["seen"]]
        return learner

