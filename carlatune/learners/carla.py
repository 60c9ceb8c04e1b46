"""CARLA: one automaton per parameter, all told the same reward (thesis 2.3.3, 5.1-5.4).

With one parameter this is the single-agent CARLA; with several it is the team of
independent learners of the game setting (5.4, 6.1.2). Options are those of
:data:`carlatune.learners.automaton.CARLA_OPTIONS`; the defaults are the thesis's CARLA+
(alpha 0.1, lambda 0.2, adaptive spreading rate and standardized rewards).
``adaptive_spread=False, standardize=False`` is Howell's original.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from carlatune.learners.automaton import CARLA_OPTIONS, Automaton
from carlatune.learners.base import Bounds, Candidate
from carlatune.learners.box import BoxLearner
from carlatune.learners.options import Option
from carlatune.learners.pending import check_reward, check_told

#: peak density (the uniform's is 1) below which a policy is nearly flat: its mode then
#: means nothing, and the best trial measured so far is recommended instead
FLAT_PEAK = 1.5


class CARLA(BoxLearner):
    """A team of independent CARLAs, one per parameter, sharing the reward."""

    kind: ClassVar[str] = "carla"
    OPTIONS: ClassVar[dict[str, Option]] = CARLA_OPTIONS

    def __init__(self, bounds: Bounds, *, seed: int | None = None, **options: Any) -> None:
        super().__init__(bounds, seed=seed, **options)
        self.agents = [Automaton(self.options) for _ in self.space.names]
        self.best: tuple[Candidate, float] | None = None

    # -- protocol --------------------------------------------------------------------------

    def ask(self) -> Candidate:
        if self.pending is None:
            unit = [agent.sample(self.rng) for agent in self.agents]
            self.pending_unit = unit
            self.pending = {n: self.space.from_unit(i, x)
                            for i, (n, x) in enumerate(zip(self.space.names, unit, strict=True))}
        return dict(self.pending)

    def tell(self, candidate: Mapping[str, float], reward: float) -> None:
        value = check_reward(self.kind, reward)
        check_told(self.kind, self.pending, candidate)
        assert self.pending is not None and self.pending_unit is not None
        for agent, x in zip(self.agents, self.pending_unit, strict=True):
            agent.update(x, value)
        if self.best is None or value > self.best[1]:
            self.best = (dict(self.pending), value)
        self.pending = None
        self.pending_unit = None
        self.trials += 1

    def recommend(self) -> Candidate:
        """The mode of each parameter's policy; while every policy is still nearly flat
        (peak below FLAT_PEAK times the uniform's) the best trial so far, and the midpoint
        before any trial."""
        if self.best is not None and all(a.mix.peak() < FLAT_PEAK for a in self.agents):
            return dict(self.best[0])
        return {n: self.space.from_unit(i, agent.mix.mode())
                for i, (n, agent) in enumerate(zip(self.space.names, self.agents, strict=True))}

    def convergence(self) -> float:
        """The least converged parameter's conv_k (eq 5.23)."""
        return min(agent.convergence() for agent in self.agents)

    def param_bounds(self) -> dict[str, tuple[float, float]]:
        return self.space.bounds()

    def density(self, name: str, x: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """The exact policy density of ``name`` at engineering values ``x`` (per unit)."""
        i = self.space.index(name)
        unit = (np.asarray(x, dtype=float) - self.space.lows[i]) / self.space.span(i)
        return np.asarray(self.agents[i].mix.pdf(unit) / self.space.span(i), dtype=float)

    def spreads(self) -> dict[str, float]:
        """Current spreading rate per parameter, as a fraction of its range."""
        return {n: a.spread_now() for n, a in zip(self.space.names, self.agents, strict=True)}

    # -- state -----------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return self.common_state(
            agents=[a.state_dict() for a in self.agents],
            best=None if self.best is None else [self.best[0], self.best[1]])

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> CARLA:
        learner = cls.restore_common(state)
        learner.agents = [Automaton.from_state(learner.options, a) for a in state["agents"]]
        best = state["best"]
        learner.best = None if best is None else (
            {n: float(v) for n, v in learner.in_order(best[0]).items()}, float(best[1]))
        return learner


