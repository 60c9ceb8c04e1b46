"""A trust-region search from the baseline: where the default learner's first draws go.

Before the local quadratic model (:mod:`carlatune.learners.localmodel`) has its trials, a
density that is half uniform spends some of its draws far from a working controller. This
search spends them near it instead, as a derivative-free trust-region method does: the
baseline first, then a step of ``rho`` along each coordinate, then steps of ``rho`` up the
gradient of a linear fit of the trials nearest the best one; a step that does not beat the
best trial halves ``rho``. The trials are told to the densities like any other, so the
policy follows them where they pay.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

#: the first step, a fraction of each parameter's range
RHO_START = 1.0 / 6.0


class TrustRegion:
    """The search's state in unit coordinates: its centre (the best trial so far), the
    step ``rho`` and the trials it proposed."""

    def __init__(self, start: Sequence[float], rho: float = RHO_START) -> None:
        self.centre = [min(1.0, max(0.0, float(v))) for v in start]
        self.rho = float(rho)
        self.best: float | None = None
        self.points: list[tuple[list[float], float]] = []
        self.started = False
        self.probes = 0

    @property
    def dim(self) -> int:
        return len(self.centre)

    def propose(self) -> list[float]:
        """The next trial: the centre, a coordinate probe, or a step up the fitted slope."""
        c = np.asarray(self.centre)
        if not self.started:
            return list(self.centre)
        if self.probes < self.dim:
            i = self.probes
            x = c.copy()
            x[i] = c[i] + self.rho if c[i] + self.rho <= 1.0 else c[i] - self.rho
            return [float(v) for v in np.clip(x, 0.0, 1.0)]
        g = self._slope()
        if g is None:
            # a flat fit (every nearby reward equal): a step along the first parameter,
            # which the next fit sees
            x = c.copy()
            x[self.probes % self.dim] += self.rho
            return [float(v) for v in np.clip(x, 0.0, 1.0)]
        return [float(v) for v in np.clip(c + self.rho * g, 0.0, 1.0)]

    def _slope(self) -> np.ndarray | None:
        """The unit direction of a linear fit's gradient over the trials nearest the
        centre, or None where it is flat or under-determined."""
        pts = np.asarray([x for x, _ in self.points])
        ys = np.asarray([r for _, r in self.points])
        c = np.asarray(self.centre)
        k = min(len(pts), 2 * self.dim + 1)
        if k < self.dim + 1:
            return None
        near = np.argsort(np.linalg.norm(pts - c, axis=1), kind="stable")[:k]
        design = np.column_stack([np.ones(k), pts[near] - c])
        coef, *_ = np.linalg.lstsq(design, ys[near] - ys[near].mean(), rcond=None)
        g = coef[1:]
        norm = float(np.linalg.norm(g))
        if not np.isfinite(norm) or norm <= 0.0:
            return None
        return np.asarray(g / norm)

    def told(self, x: Sequence[float], reward: float | None) -> None:
        """A proposed trial's outcome (None: it failed, no better than any)."""
        if reward is not None:
            self.points.append(([float(v) for v in x], float(reward)))
        better = reward is not None and (self.best is None or reward > self.best)
        if better:
            assert reward is not None
            self.best = float(reward)
            self.centre = [float(v) for v in x]
        if not self.started:
            self.started = True
        elif self.probes < self.dim:
            self.probes += 1
        elif not better:
            self.rho *= 0.5

    def state_dict(self) -> dict[str, Any]:
        return {"centre": list(self.centre), "rho": self.rho, "best": self.best,
                "started": self.started, "probes": self.probes,
                "points": [[list(x), r] for x, r in self.points]}

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> TrustRegion:
        out = cls(state["centre"], state["rho"])
        out.best = None if state["best"] is None else float(state["best"])
        out.started = bool(state["started"])
        out.probes = int(state["probes"])
        out.points = [([float(v) for v in x], float(r)) for x, r in state["points"]]
        return out
