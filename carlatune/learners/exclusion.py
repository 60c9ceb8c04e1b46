"""ESCARLA's exclusion map (Fig 5.4): a region is cut out and the rest stretched over [0, 1].

An agent keeps learning on a *virtual* unit interval; the map sends it onto what remains of
the real one, each remaining piece receiving a share of [0, 1] proportional to its length,
so the remaining actions stay equally eligible. Exclusions accumulate phase after phase.
"""

from __future__ import annotations

import bisect
from collections.abc import Mapping, Sequence
from typing import Any


class ExclusionMap:
    """Piecewise-linear bijection from [0, 1] onto [0, 1] minus the excluded intervals."""

    def __init__(self, pieces: Sequence[tuple[float, float]] = ((0.0, 1.0),)) -> None:
        self.pieces = [(float(a), float(b)) for a, b in pieces]
        self._index()

    def _index(self) -> None:
        total = sum(b - a for a, b in self.pieces)
        self.remaining = total
        self.starts: list[float] = []  # virtual coordinate where each piece begins
        acc = 0.0
        for a, b in self.pieces:
            self.starts.append(acc / total)
            acc += b - a

    def forward(self, v: float) -> float:
        """Virtual -> real."""
        v = min(1.0, max(0.0, v))
        i = max(0, bisect.bisect_right(self.starts, v) - 1)
        a, b = self.pieces[i]
        x = a + (v - self.starts[i]) * self.remaining
        return min(b, max(a, x))

    def inverse(self, x: float) -> float:
        """Real -> virtual; a real point inside an excluded gap maps to the gap's edge."""
        for (a, b), s in zip(self.pieces, self.starts, strict=True):
            if x <= b:
                return s + (max(x, a) - a) / self.remaining
        return 1.0

    def exclude(self, low: float, high: float, keep: float = 0.02) -> bool:
        """Remove the real interval [low, high]; refuse (False) if less than ``keep`` of the
        range would remain, since an agent needs somewhere left to explore."""
        low, high = max(0.0, low), min(1.0, high)
        if high <= low:
            return False
        pieces: list[tuple[float, float]] = []
        for a, b in self.pieces:
            if b <= low or a >= high:
                pieces.append((a, b))
                continue
            if a < low:
                pieces.append((a, low))
            if b > high:
                pieces.append((high, b))
        pieces = [(a, b) for a, b in pieces if b - a > 1e-12]
        if not pieces or sum(b - a for a, b in pieces) < keep:
            return False
        self.pieces = pieces
        self._index()
        return True

    def state_dict(self) -> dict[str, Any]:
        return {"pieces": [[a, b] for a, b in self.pieces]}

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> ExclusionMap:
        return cls([(a, b) for a, b in state["pieces"]])
