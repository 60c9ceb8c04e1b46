"""What the learners over a box of parameters share: declared options, a random stream of
their own, the one pending candidate between ask and tell, and that part of their state.

A subclass sets up its own policy after ``super().__init__`` and puts its own fields into
:meth:`BoxLearner.common_state` / takes them from :meth:`BoxLearner.restore_common`; the
rest of the state round-trip (the version check, the random stream, the pending candidate)
is here once.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar, Self

from carlatune.errors import UsageError
from carlatune.learners.base import Bounds, Candidate, Learner
from carlatune.learners.options import Option, resolve
from carlatune.learners.rngstate import make_rng, rng_from_json, rng_to_json
from carlatune.learners.space import Space

#: 2: the bounds are a list of [name, low, high] in the profile's order (a mapping came
#: back in sorted order from JSON written with sorted keys, and with it the densities of one
#: parameter under the name of another); 3: carla-budget keeps the loop's hints apart from
#: its options (an older checkpoint is a cache: the tuner rebuilds the learner from the
#: journal)
STATE_VERSION = 3


def check_state(kind: str, state: Mapping[str, Any]) -> None:
    if not isinstance(state, Mapping) or state.get("kind") != kind:
        got = state.get("kind") if isinstance(state, Mapping) else type(state).__name__
        raise UsageError(f"learner state: expected a {kind!r} state, got {got!r}")
    if state.get("version") != STATE_VERSION:
        raise UsageError(f"learner state: version {state.get('version')!r} of {kind!r} is not "
                         f"supported (expected {STATE_VERSION})")


class BoxLearner(Learner):
    """A learner over the box ``bounds`` with the options ``OPTIONS`` declares."""

    OPTIONS: ClassVar[dict[str, Option]] = {}

    def __init__(self, bounds: Bounds, *, seed: int | None = None, **options: Any) -> None:
        self.space = Space(bounds)
        self.options = self.check_options(options)
        self.rng = make_rng(seed)
        self.pending: Candidate | None = None
        self.pending_unit: list[float] | None = None
        self.trials = 0

    def check_options(self, given: Mapping[str, Any]) -> dict[str, Any]:
        """The full option set from ``given`` (``self.space`` is set): the declared checks;
        a learner whose options depend on each other or on the space adds its own."""
        return resolve(self.kind, self.OPTIONS, given)

    def common_state(self, **own: Any) -> dict[str, Any]:
        """The state every box learner has, plus the subclass's ``own`` fields."""
        # the bounds as a list, not a mapping: the order of the parameters is the order of
        # every per-parameter list of the state, and JSON objects have none
        return {"kind": self.kind, "version": STATE_VERSION,
                "bounds": [[n, lo, hi] for n, (lo, hi) in self.space.bounds().items()],
                "options": dict(self.options), "rng": rng_to_json(self.rng),
                "pending": self.pending, "pending_unit": self.pending_unit,
                "trials": self.trials, **own}

    def in_order(self, by_name: Mapping[str, Any]) -> dict[str, Any]:
        """``by_name`` (a candidate, an interval per parameter) in the parameters' order:
        a mapping read back from JSON with sorted keys has lost it."""
        return {n: by_name[n] for n in self.space.names}

    @classmethod
    def restore_common(cls, state: Mapping[str, Any], **arguments: Any) -> Self:
        """A learner built from ``state``'s bounds and options (and the constructor's other
        ``arguments``, the hints of a learner that takes them) with its random stream,
        pending candidate and trial count restored; the subclass restores the rest."""
        check_state(cls.kind, state)
        learner = cls({str(n): (lo, hi) for n, lo, hi in state["bounds"]}, seed=0,
                      **arguments, **state["options"])
        learner.rng = rng_from_json(state["rng"])
        pending = state["pending"]
        learner.pending = None if pending is None else \
            {n: float(v) for n, v in learner.in_order(pending).items()}
        learner.pending_unit = state["pending_unit"]
        learner.trials = int(state["trials"])
        return learner
