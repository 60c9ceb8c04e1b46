"""The learners of the dissertation, behind one ask/tell protocol (:mod:`.base`)."""

from carlatune.learners.base import Bounds, Candidate, Learner

__all__ = ["Bounds", "Candidate", "Learner"]
