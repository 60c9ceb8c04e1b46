"""The learners of the dissertation, behind one ask/tell protocol (:mod:`.base`).

``BudgetCARLA`` (``carla-budget``, the default of profiles: CARLA warm-started on the
baseline, with a reward-penalty update and a schedule tied to the trial budget),
``CARLA`` (a team of independent automata, one per parameter; Howell's original and the
thesis's variants as options), ``ESCARLA`` (exploring phases with exclusions), and the
baselines ``CALA`` and ``HOO``. ``make_learner(kind, bounds, seed=..., **options)`` builds
one by the name a profile uses, ``hints={"baseline": {...}, "trials": N}`` passing on what
the loop knows. See docs/algorithms.md.
"""

from carlatune.learners.base import Bounds, Candidate, Learner
from carlatune.learners.budget import BudgetCARLA
from carlatune.learners.cala import CALA
from carlatune.learners.carla import CARLA
from carlatune.learners.escarla import ESCARLA
from carlatune.learners.hoo import HOO
from carlatune.learners.registry import (
    DEFAULT_LEARNER,
    LEARNERS,
    learner_class,
    learner_from_state,
    make_learner,
)

__all__ = ["CALA", "CARLA", "DEFAULT_LEARNER", "ESCARLA", "HOO", "LEARNERS", "Bounds",
           "BudgetCARLA", "Candidate", "Learner", "learner_class", "learner_from_state",
           "make_learner"]
