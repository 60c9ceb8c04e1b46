"""CALA (Thathachar & Sastry 2004; thesis 2.3.1, Alg 2.3), a baseline with the same interface.

A normal policy N(mu, sigma) per parameter on the unit interval, moved along the reward
difference between a sampled action and the mean (eq 2.5, 2.6). CALA needs the reward of
the mean as well, so one update takes two trials: asks alternate between the mean joint
action and a sampled one. Samples outside the range are clipped to it (the applied action
is what the update uses). Eq 2.6 as printed subtracts r^mu from itself; the update below
uses ``r^u - r^mu`` as eq 2.5 and the source do.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.stats import norm

from carlatune.learners.base import Bounds, Candidate
from carlatune.learners.box import BoxLearner
from carlatune.learners.options import Option, non_negative, positive
from carlatune.learners.pending import check_reward, check_told

CALA_OPTIONS: dict[str, Option] = {
    "alpha": Option(0.01, positive, "a positive float", "step size"),
    "sigma_lower": Option(0.03, positive, "a positive float", "sigma_L, fraction of range"),
    "k_plus": Option(5.0, non_negative, "a float >= 0", "K+, pull of sigma toward sigma_L"),
    "mu0": Option(0.0, lambda v: isinstance(v, int | float) and 0 <= v <= 1,
                  "a float in [0, 1]", "initial mean, fraction of range"),
    "sigma0": Option(1.0, positive, "a positive float", "initial sigma, fraction of range"),
}


class CALA(BoxLearner):
    """Continuous action learning automata, one per parameter, sharing the reward."""

    kind: ClassVar[str] = "cala"
    OPTIONS: ClassVar[dict[str, Option]] = CALA_OPTIONS

    def __init__(self, bounds: Bounds, *, seed: int | None = None, **options: Any) -> None:
        super().__init__(bounds, seed=seed, **options)
        n = len(self.space)
        self.mu = [float(self.options["mu0"])] * n
        self.sigma = [float(self.options["sigma0"])] * n
        self.stage = "mean"               # which half of the pair is asked next
        self.reward_mean: float | None = None

    def ask(self) -> Candidate:
        if self.pending is None:
            if self.stage == "mean":
                unit = list(self.mu)
            else:
                sl = self.options["sigma_lower"]
                unit = [min(1.0, max(0.0, float(self.rng.normal(m, max(sl, s)))))
                        for m, s in zip(self.mu, self.sigma, strict=True)]
            self.pending_unit = unit
            self.pending = {n: self.space.from_unit(i, x)
                            for i, (n, x) in enumerate(zip(self.space.names, unit, strict=True))}
        return dict(self.pending)

    def tell(self, candidate: Mapping[str, float], reward: float) -> None:
        value = check_reward(self.kind, reward)
        check_told(self.kind, self.pending, candidate)
        assert self.pending_unit is not None
        if self.stage == "mean":
            self.reward_mean = value
            self.stage = "sample"
        else:
            assert self.reward_mean is not None
            alpha, sl, kp = (self.options[k] for k in ("alpha", "sigma_lower", "k_plus"))
            for i, u in enumerate(self.pending_unit):
                mu, sigma = self.mu[i], self.sigma[i]
                s = max(sl, sigma)
                gain = (value - self.reward_mean) / s
                z = (u - mu) / s
                self.mu[i] = min(1.0, max(0.0, mu + alpha * gain * z))                 # eq 2.5
                self.sigma[i] = sigma + alpha * gain * (z * z - 1.0) - alpha * kp * (sigma - sl)
            self.stage = "mean"
            self.reward_mean = None
        self.pending = None
        self.pending_unit = None
        self.trials += 1

    def tell_failed(self, candidate: Mapping[str, float]) -> None:
        """A trial without a reward gives no half of a pair: the policy stays as it is and
        the same half is asked again (the mean once more, or a new sample against the
        mean's reward already measured)."""
        check_told(self.kind, self.pending, candidate)
        self.pending = None
        self.pending_unit = None
        self.trials += 1

    def recommend(self) -> Candidate:
        return {n: self.space.from_unit(i, m)
                for i, (n, m) in enumerate(zip(self.space.names, self.mu, strict=True))}

    def param_bounds(self) -> dict[str, tuple[float, float]]:
        return self.space.bounds()

    def density(self, name: str, x: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """The normal policy's density inside the range (the mass a draw would have outside
        is clipped onto the bounds and not shown)."""
        i = self.space.index(name)
        unit = (np.asarray(x, dtype=float) - self.space.lows[i]) / self.space.span(i)
        sd = max(self.options["sigma_lower"], self.sigma[i])
        dens = norm.pdf(unit, loc=self.mu[i], scale=sd) / self.space.span(i)
        return np.asarray(np.where((unit >= 0) & (unit <= 1), dens, 0.0), dtype=float)

    def convergence(self) -> float:
        """1 - sqrt(12) sigma as for CARLA (eq 5.23), with sigma the policy's own."""
        sl = self.options["sigma_lower"]
        return min(1.0, max(0.0, min(1.0 - 12 ** 0.5 * max(sl, s) for s in self.sigma)))

    def state_dict(self) -> dict[str, Any]:
        return self.common_state(mu=self.mu, sigma=self.sigma, stage=self.stage,
                                 reward_mean=self.reward_mean)

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> CALA:
        learner = cls.restore_common(state)
        learner.mu = [float(v) for v in state["mu"]]
        learner.sigma = [float(v) for v in state["sigma"]]
        learner.stage = str(state["stage"])
        learner.reward_mean = state["reward_mean"]
        return learner
