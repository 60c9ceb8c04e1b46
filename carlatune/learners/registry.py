"""Learners by name, as a profile names them (``learner: {type: carla, alpha: 0.1}``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from carlatune.errors import UsageError
from carlatune.learners.base import Learner
from carlatune.learners.budget import BudgetCARLA
from carlatune.learners.cala import CALA
from carlatune.learners.carla import CARLA
from carlatune.learners.escarla import ESCARLA
from carlatune.learners.hoo import HOO
from carlatune.names import suggest

LEARNERS: dict[str, type[Learner]] = {"carla-budget": BudgetCARLA, "carla": CARLA,
                                      "escarla": ESCARLA, "cala": CALA, "hoo": HOO}

#: the learner of a profile that names none
DEFAULT_LEARNER = "carla-budget"


def learner_class(kind: str) -> type[Learner]:
    """The class registered as ``kind``; UsageError with a suggestion if there is none."""
    try:
        return LEARNERS[kind]
    except (KeyError, TypeError):
        raise UsageError(f"unknown learner {kind!r}{suggest(str(kind), LEARNERS)}; "
                         f"known: {', '.join(LEARNERS)}") from None


def make_learner(kind: str, bounds: Mapping[str, tuple[float, float]], *, seed: int | None,
                 hints: Mapping[str, Any] | None = None, **options: Any) -> Learner:
    """A fresh learner of ``kind`` over ``bounds``; unknown options are refused by name.

    ``hints`` is what the loop knows: ``{"baseline": {name: value}, "trials": N}``. Only
    learners whose class sets ``uses_hints`` receive it, and each uses it only where its
    options say so (the faithful variants of the thesis ignore it).
    """
    cls: Any = learner_class(kind)
    if hints is not None and getattr(cls, "uses_hints", False):
        learner: Learner = cls(bounds, seed=seed, hints=hints, **options)
    else:
        learner = cls(bounds, seed=seed, **options)
    return learner


def learner_from_state(state: Mapping[str, Any]) -> Learner:
    """Rebuild any registered learner from its ``state_dict()``."""
    if not isinstance(state, Mapping) or "kind" not in state:
        raise UsageError("learner state: not a learner state (no 'kind')")
    return learner_class(str(state["kind"])).from_state(state)
