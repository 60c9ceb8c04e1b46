"""One CARLA on the unit interval, with every variant of the thesis as an option.

- ``adaptive_spread=False, standardize=False``: Howell's original (Alg 2.5, in the exact
  form of Alg 5.1): fixed spreading rate, raw rewards (negative ones reinforce nothing).
- ``adaptive_spread``: eq 5.23-5.24, ``lambda_k = lambda (1 - conv_k)``, ``conv_k`` from
  the standard deviation of the last ``window`` actions (Alg 5.2).
- ``standardize``: eq 5.25 over the last ``horizon`` raw rewards (Alg 5.3): the first
  ``horizon`` trials only collect rewards, then any real-valued reward works.
- ``spread_min``: a floor on the spreading rate, for non-stationary problems (6.1.1, 6.2.3).
- ``bias="up"|"down"``: the wire winder's biased exploration (6.2.3.2): once settled (the
  spreading rate at its floor and the last reward not below the recent mean), the uniform
  number fed to F^-1 is drawn from a linear density sloping toward larger (or smaller)
  actions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from carlatune.learners.mixture import Mixture
from carlatune.learners.options import (
    Option,
    boolean,
    count,
    non_negative,
    one_of,
    optional,
    positive,
)

_SQRT_2PI = math.sqrt(2.0 * math.pi)
_SQRT12 = math.sqrt(12.0)
_MIN_SPREAD = 1e-6

CARLA_OPTIONS: dict[str, Option] = {
    "alpha": Option(0.1, positive, "a positive float", "learning rate (eq 2.7)"),
    "spread": Option(0.2, positive, "a positive float",
                     "spreading rate lambda, as a fraction of the range (eq 2.7)"),
    "adaptive_spread": Option(True, boolean, "true or false",
                              "tune the spreading rate from convergence (eq 5.23-5.24)"),
    "standardize": Option(True, boolean, "true or false",
                          "z-score rewards over the horizon (eq 5.25)"),
    "horizon": Option(20, count(2), "an integer >= 2", "K_r, rewards kept to standardize"),
    "window": Option(30, count(2), "an integer >= 2",
                     "actions kept to measure convergence (sigma_k of eq 5.23)"),
    "spread_min": Option(0.0, non_negative, "a float >= 0",
                         "floor of the spreading rate (non-stationary problems)"),
    "bias": Option(None, one_of(None, "up", "down"), "null, 'up' or 'down'",
                   "biased exploration once settled (wire winder, 6.2.3.2)"),
    "bias_slope": Option(1.0, lambda v: isinstance(v, int | float) and 0 < v <= 2,
                         "a float in (0, 2]", "slope of the linear density of the bias"),
    "mass_spread": Option("current", one_of("current", "initial"), "'current' or 'initial'",
                          "spreading rate in delta of eq 5.6: lambda_k (Alg 5.2) or the "
                          "initial lambda (Alg 5.3 line 19 as printed)"),
    "max_bells": Option(10000, optional(count(16)), "null or an integer >= 16",
                        "memory cap: older bells are folded into a histogram"),
    "cells": Option(2048, count(16), "an integer >= 16", "histogram cells of the folded base"),
}


def _linear_draw(t: float, slope: float) -> float:
    """Inverse CDF of the density 1 + slope (v - 1/2) on [0, 1] at the uniform ``t``."""
    # G(v) = v + slope (v^2 - v) / 2 = t, solved for the root in [0, 1]
    a = slope / 2.0
    b = 1.0 - a
    return (-b + math.sqrt(b * b + 4.0 * a * t)) / (2.0 * a)


class Window:
    """The last ``size`` values with their mean and standard deviation in O(1) per push.

    Sums are kept about a reference value (the first one seen) so that rewards with a large
    offset, costs of -1e4 say, lose no precision; they are recomputed from scratch every
    ``size`` pushes so rounding cannot drift.
    """

    def __init__(self, size: int) -> None:
        self.size = size
        self.values: list[float] = []
        self.ref = 0.0
        self.s1 = 0.0
        self.s2 = 0.0
        self.pushes = 0

    def __len__(self) -> int:
        return len(self.values)

    def full(self) -> bool:
        return len(self.values) >= self.size

    def push(self, x: float) -> None:
        if not self.values and self.pushes == 0:
            self.ref = x
        self.values.append(x)
        d = x - self.ref
        self.s1 += d
        self.s2 += d * d
        if len(self.values) > self.size:
            old = self.values.pop(0) - self.ref
            self.s1 -= old
            self.s2 -= old * old
        self.pushes += 1
        if self.pushes % self.size == 0:
            self.ref = self.values[-1]
            ds = [v - self.ref for v in self.values]
            self.s1 = math.fsum(ds)
            self.s2 = math.fsum(d * d for d in ds)

    def mean(self) -> float:
        return self.ref + self.s1 / len(self.values)

    def std(self) -> float:
        n = len(self.values)
        m = self.s1 / n
        return math.sqrt(max(0.0, self.s2 / n - m * m))

    def state_dict(self) -> dict[str, Any]:
        return {"size": self.size, "values": list(self.values), "ref": self.ref,
                "s1": self.s1, "s2": self.s2, "pushes": self.pushes}

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> Window:
        w = cls(int(state["size"]))
        w.values = [float(v) for v in state["values"]]
        w.ref, w.s1, w.s2 = float(state["ref"]), float(state["s1"]), float(state["s2"])
        w.pushes = int(state["pushes"])
        return w


class Automaton:
    """A single stateless CARLA learner on [0, 1] (sampling and update, no bookkeeping)."""

    def __init__(self, options: Mapping[str, Any]) -> None:
        self.opt = dict(options)
        self.mix = Mixture(cells=self.opt["cells"], max_bells=self.opt["max_bells"])
        self.actions = Window(self.opt["window"])
        self.rewards = Window(self.opt["horizon"])
        self.last_scaled = 0.5
        self.tells = 0

    # -- convergence and spreading rate ----------------------------------------------------

    def sigma(self) -> float:
        """Standard deviation of the recent actions; that of the uniform until they fill."""
        if not self.actions.full():
            return 1.0 / _SQRT12
        return self.actions.std()

    def convergence(self) -> float:
        """conv_k of eq 5.23 on the unit range, clipped to [0, 1]."""
        return min(1.0, max(0.0, 1.0 - _SQRT12 * self.sigma()))

    def spread_now(self) -> float:
        lam = self.opt["spread"]
        if self.opt["adaptive_spread"]:
            lam *= 1.0 - self.convergence()
        return max(lam, self.opt["spread_min"], _MIN_SPREAD)

    def biased(self) -> bool:
        if self.opt["bias"] is None or self.opt["spread_min"] <= 0:
            return False
        settled = self.spread_now() <= self.opt["spread_min"] * (1.0 + 1e-9)
        return settled and self.last_scaled >= 0.5

    # -- the two halves of a step -----------------------------------------------------------

    def sample(self, rng: np.random.Generator) -> float:
        if self.biased():
            t = _linear_draw(rng.random(), self.opt["bias_slope"])
            if self.opt["bias"] == "down":
                t = 1.0 - t
            return self.mix.quantile(t)
        return self.mix.sample(rng)

    def scale_reward(self, reward: float) -> float | None:
        """The reward fed to the update: raw (>= 0) or standardized (eq 5.25); None while
        the standardization horizon is still filling (Alg 5.3 only collects then)."""
        if not self.opt["standardize"]:
            return max(0.0, reward)
        self.rewards.push(reward)
        if not self.rewards.full():
            return None
        mean, sd = self.rewards.mean(), self.rewards.std()
        if sd <= 1e-12 * max(1.0, abs(mean)):
            return 0.5  # every recent reward equal: no action is better than another
        return max(0.0, 0.5 + (reward - mean) / (2.0 * sd))

    def update(self, action: float, reward: float) -> None:
        self.tells += 1
        self.actions.push(action)
        scaled = self.scale_reward(reward)
        if scaled is None:
            return
        self.last_scaled = scaled
        lam = self.spread_now()
        mass_lam = lam if self.opt["mass_spread"] == "current" else self.opt["spread"]
        delta = scaled * self.opt["alpha"] * mass_lam * _SQRT_2PI  # eq 5.6
        self.mix.add(action, lam, delta)

    def fail(self, action: float) -> None:
        """A trial of ``action`` that gave no reward: reward-inaction's answer to the worst
        outcome, no reinforcement. The action still counts among the recent ones (it is
        what the policy drew); the rewards' window does not see it (it has no number)."""
        self.tells += 1
        self.actions.push(action)
        self.last_scaled = 0.0

    # -- state -----------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return {"mixture": self.mix.state_dict(), "actions": self.actions.state_dict(),
                "rewards": self.rewards.state_dict(), "last_scaled": self.last_scaled,
                "tells": self.tells}

    @classmethod
    def from_state(cls, options: Mapping[str, Any], state: Mapping[str, Any]) -> Automaton:
        a = cls(options)
        a.mix = Mixture.from_state(state["mixture"])
        a.actions = Window.from_state(state["actions"])
        a.rewards = Window.from_state(state["rewards"])
        a.last_scaled = float(state["last_scaled"])
        a.tells = int(state["tells"])
        return a
