"""check_learner over every registered learner, and on learners that break the protocol."""

from __future__ import annotations

import math
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from carlatune.errors import UsageError
from carlatune.learners import LEARNERS, Learner, make_learner
from carlatune.learners.check import LearnerCheckError, check_learner

ONE = {"kp": (0.5, 40.0)}
# not in sorted order: a state that loses the parameters' order shows here
THREE = {"kp": (0.5, 40.0), "ki": (0.0, 2.0), "kd": (-1.0, 1.0)}


@pytest.mark.parametrize("kind", sorted(LEARNERS))
@pytest.mark.parametrize("bounds", [ONE, THREE], ids=["one", "three"])
def test_every_registered_learner_keeps_the_protocol(kind: str,
                                                     bounds: Mapping[str, Any]) -> None:
    hints = {"baseline": {n: lo + 0.3 * (hi - lo) for n, (lo, hi) in bounds.items()},
             "trials": 40}
    check_learner(lambda: make_learner(kind, bounds, seed=3, hints=hints), trials=80)


class Toy(Learner):
    """Uniform proposals, kept to the protocol unless a flag breaks one promise of it."""

    kind = "toy"

    def __init__(self, bounds: Mapping[str, tuple[float, float]], *, seed: int = 0,
                 breaks: str = "") -> None:
        self.bounds = dict(bounds)
        self.rng = np.random.default_rng(seed)
        self.breaks = breaks
        self.pending: dict[str, float] | None = None
        self.best: tuple[float, dict[str, float]] | None = None

    def ask(self) -> dict[str, float]:
        if self.pending is None or self.breaks == "ask-repeats":
            self.pending = {k: float(self.rng.uniform(a, b)) for k, (a, b) in
                            self.bounds.items()}
        if self.breaks == "bounds":
            return {k: self.bounds[k][1] + 1.0 for k in self.pending}
        return dict(self.pending)

    def tell(self, candidate: Mapping[str, float], reward: float) -> None:
        if not math.isfinite(reward) and self.breaks != "nan":
            raise UsageError(f"toy: reward must be finite, got {reward!r}")
        if self.best is None or reward > self.best[0]:
            self.best = (reward, dict(candidate))
        self.pending = None
        if self.breaks == "io":  # a learner that keeps a log of its own
            with tempfile.TemporaryFile() as f:
                f.write(b"told\n")

    def tell_failed(self, candidate: Mapping[str, float]) -> None:
        self.pending = None

    def recommend(self) -> dict[str, float]:
        if self.best is None:
            return {k: (a + b) / 2 for k, (a, b) in self.bounds.items()}
        return dict(self.best[1])

    def param_bounds(self) -> dict[str, tuple[float, float]]:
        return dict(self.bounds)

    def state_dict(self) -> dict[str, Any]:
        rng = None if self.breaks == "state" else self.rng.bit_generator.state
        return {"bounds": [[k, a, b] for k, (a, b) in self.bounds.items()], "rng": rng,
                "pending": self.pending, "best": self.best, "breaks": self.breaks}

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> Toy:
        new = cls({k: (a, b) for k, a, b in state["bounds"]}, seed=99,
                  breaks=state["breaks"])
        if state["rng"] is not None:
            new.rng.bit_generator.state = state["rng"]
        pending = state["pending"]
        new.pending = None if pending is None else {k: pending[k] for k in new.bounds}
        best = state["best"]
        new.best = None if best is None else (best[0], {k: best[1][k] for k in new.bounds})
        return new


def test_a_learner_that_keeps_the_protocol_passes() -> None:
    check_learner(Toy(THREE, seed=1))


@pytest.mark.parametrize(("breaks", "message"), [
    ("bounds", "outside its bounds"),
    ("ask-repeats", "a second ask"),
    ("nan", "tell\\(candidate, nan\\) was accepted"),
    ("io", "did I/O"),
    ("state", "draw 1 was"),
])
def test_a_broken_promise_is_named(breaks: str, message: str) -> None:
    with pytest.raises(LearnerCheckError, match=f"learner 'toy': trial .*{message}"):
        check_learner(Toy(ONE, breaks=breaks), trials=30)


def test_reading_a_file_in_a_tell_is_io(tmp_path: Path) -> None:
    data = tmp_path / "table.csv"
    data.write_text("1\n")

    class Reads(Toy):
        def tell(self, candidate: Mapping[str, float], reward: float) -> None:
            super().tell(candidate, reward)
            data.read_text()

    with pytest.raises(LearnerCheckError, match=r"table\.csv"):
        check_learner(Reads(ONE), trials=10)
