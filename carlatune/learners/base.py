"""The ask/tell protocol every learner follows, and its registry.

A learner does no I/O. The tuning loop asks it for a candidate (a mapping from parameter
name to a value in engineering units), runs the trial, and tells it the reward (a finite
float, larger is better), or, for a trial that ended without one (failed or aborted), that
it failed, as optuna's ``tell(trial, state=FAIL)``: no reward is invented for it, and each
learner decides what a failure means to its policy. ``state_dict()`` is JSON-serializable
and exact: a learner rebuilt with ``from_state`` draws the same samples as the original
would have. :func:`carlatune.learners.check.check_learner` checks a learner against this
contract.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

Bounds = Mapping[str, tuple[float, float]]
Candidate = dict[str, float]


class Learner(ABC):
    """Base class of the learners: ask/tell, recommend, exact state round-trip."""

    #: the name a profile uses for it (``learner: {type: carla}``)
    kind: ClassVar[str] = ""
    #: whether the constructor takes ``hints`` (the loop's baseline and trial budget)
    uses_hints: ClassVar[bool] = False

    @abstractmethod
    def ask(self) -> Candidate:
        """Propose the next candidate, in engineering units, inside the bounds."""

    @abstractmethod
    def tell(self, candidate: Mapping[str, float], reward: float) -> None:
        """Report the reward of a candidate returned by :meth:`ask`."""

    @abstractmethod
    def tell_failed(self, candidate: Mapping[str, float]) -> None:
        """Report that the trial of a candidate returned by :meth:`ask` gave no reward (it
        failed or was aborted). It answers the ask as :meth:`tell` does."""

    @abstractmethod
    def recommend(self) -> Candidate:
        """The current best parameters, same shape as a candidate."""

    @abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """A JSON-serializable snapshot from which :meth:`from_state` continues exactly."""

    @classmethod
    @abstractmethod
    def from_state(cls, state: Mapping[str, Any]) -> Learner:
        """Rebuild a learner from :meth:`state_dict`."""

    def convergence(self) -> float:
        """How settled the policy is, in [0, 1] (1 = converged): for progress and stop rules."""
        return 0.0

    def param_bounds(self) -> dict[str, tuple[float, float]]:
        """Each parameter's (low, high), engineering units; empty if not known."""
        return {}

    def density(self, name: str, x: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """The policy's probability density of parameter ``name`` at ``x`` (engineering
        units), or None for a learner without one. For reports, not for the hot path."""
        return None

    def policy(self) -> dict[str, dict[str, float]]:
        """Mean and standard deviation of each parameter's policy (engineering units), as
        plotted in thesis Fig 6.9. Computed from :meth:`density` on a fine grid; empty for a
        learner without a density."""
        out: dict[str, dict[str, float]] = {}
        for name, (low, high) in self.param_bounds().items():
            x = np.linspace(low, high, 513)
            f = self.density(name, x)
            if f is None:
                return {}
            w = f / f.sum() if f.sum() > 0 else np.full_like(x, 1.0 / len(x))
            mean = float(np.dot(w, x))
            out[name] = {"mean": mean, "std": float(np.sqrt(np.dot(w, (x - mean) ** 2)))}
        return out
