"""The ask/tell protocol every learner follows, and its registry.

A learner does no I/O. The tuning loop asks it for a candidate (a mapping from parameter
name to a value in engineering units), runs the trial, and tells it the reward (a finite
float, larger is better). ``state_dict()`` is JSON-serializable and exact: a learner
rebuilt with ``from_state`` draws the same samples as the original would have.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

Bounds = Mapping[str, tuple[float, float]]
Candidate = dict[str, float]


class Learner(ABC):
    """Base class of the learners: ask/tell, recommend, exact state round-trip."""

    #: the name a profile uses for it (``learner: {type: carla}``)
    kind: ClassVar[str] = ""

    @abstractmethod
    def ask(self) -> Candidate:
        """Propose the next candidate, in engineering units, inside the bounds."""

    @abstractmethod
    def tell(self, candidate: Mapping[str, float], reward: float) -> None:
        """Report the reward of a candidate returned by :meth:`ask`."""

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
