"""A trust-region search from the baseline: where the default learner's first draws go.

Before the local quadratic model (:mod:`carlatune.learners.localmodel`) has its trials, a
density that is half uniform spends some of its draws far from a working controller. This
search spends them near it instead, as a derivative-free trust-region method does: the
baseline first, then a step of ``rho`` along each coordinate, then steps of ``rho`` up the
gradient of a linear fit of the trials nearest the best one. A step that does not beat the
best trial halves ``rho``; the :data:`POLL_AFTER`-th such step in a row starts a poll of
the coordinates instead (a pattern search's: ``rho`` either way along each parameter, the
fitted slope's side of its steepest parameter first). The first poll point that beats the
best trial ends the poll; a poll in which none does halves ``rho``. The trials are told to
the densities like any other, so the policy follows them where they pay.

Why both: a linear fit over trials a sixth of the range apart can point off a curved
reward, and steps along it then fail however short (on an integrating loop the search
re-asked one point for 20 trials); the coordinates find the way on. Polling after the
first failed step instead cost the noise-free machines the cheap convergence of halving:
a poll spends up to two trials per parameter at the whole step, where halving spends one
at half of it (docs/performance.md, "The search's poll").
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

#: the first step, a fraction of each parameter's range
RHO_START = 1.0 / 6.0
#: failed steps in a row (each halving ``rho``) after which the search polls
POLL_AFTER = 2
#: two trials closer than this (in unit coordinates) are the same point
SAME = 1e-9
#: the least step: a search whose ``rho`` has halved below this has converged and
#: re-measures its best trial
RHO_MIN = 1e-6


class TrustRegion:
    """The search's state in unit coordinates: its centre (the best trial so far), the
    step ``rho``, the trials it proposed, its failed steps in a row and the poll moves
    still to try."""

    def __init__(self, start: Sequence[float], rho: float = RHO_START) -> None:
        self.centre = [min(1.0, max(0.0, float(v))) for v in start]
        self.rho = float(rho)
        self.best: float | None = None
        self.points: list[tuple[list[float], float]] = []
        self.started = False
        self.probes = 0
        #: steps up the slope in a row that did not beat the best trial
        self.fails = 0
        #: the poll's moves still to try, (parameter, +1 or -1); empty: not polling
        self.poll: list[tuple[int, int]] = []

    @property
    def dim(self) -> int:
        return len(self.centre)

    def propose(self) -> list[float]:
        """The next trial: the centre, a coordinate probe, a step up the fitted slope or a
        poll point."""
        c = np.asarray(self.centre)
        if not self.started:
            return list(self.centre)
        if self.probes < self.dim:
            i = self.probes
            x = c.copy()
            x[i] = c[i] + self.rho if c[i] + self.rho <= 1.0 else c[i] - self.rho
            return [float(v) for v in np.clip(x, 0.0, 1.0)]
        # each pass returns a trial or halves rho, and a smaller rho reaches points not
        # yet measured until it is RHO_MIN
        while self.rho >= RHO_MIN:
            if not self.poll:
                g = self._slope()
                if g is not None:
                    x = np.clip(c + self.rho * g, 0.0, 1.0)
                    if not self._tried(x):
                        return [float(v) for v in x]
                # a flat fit (every nearby reward equal), or a step the box clips onto a
                # trial already measured: the coordinates instead
                self._start_poll(g)
            while self.poll:
                i, s = self.poll[0]
                x = c.copy()
                x[i] += s * self.rho
                if 0.0 <= x[i] <= 1.0 and not self._tried(x):
                    return [float(v) for v in x]
                # off the box, or measured already and no better than the centre
                del self.poll[0]
            self.rho *= 0.5
        return list(self.centre)

    def _tried(self, x: np.ndarray) -> bool:
        return any(float(np.max(np.abs(np.asarray(p) - x))) < SAME
                   for p in [self.centre, *(p for p, _ in self.points)])

    def _start_poll(self, g: np.ndarray | None) -> None:
        """The poll's moves: the parameters steepest first, each first to the slope's side."""
        if g is None:
            g = np.ones(self.dim)
        order = np.argsort(-np.abs(g), kind="stable")
        self.poll = [(int(i), s) for i in order
                     for s in ((1, -1) if g[i] >= 0 else (-1, 1))]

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
        polling = bool(self.poll)
        stepped = self.started and self.probes >= self.dim and not polling
        # the slope the step went up, before this trial joins the fit
        g = self._slope() if stepped else None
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
        elif better:
            self.poll, self.fails = [], 0
        elif polling:
            del self.poll[0]
            if not self.poll:
                self.rho *= 0.5
        elif self.fails + 1 >= POLL_AFTER:
            self.fails = 0
            self._start_poll(g)
        else:
            self.fails += 1
            self.rho *= 0.5

    def state_dict(self) -> dict[str, Any]:
        return {"centre": list(self.centre), "rho": self.rho, "best": self.best,
                "started": self.started, "probes": self.probes, "fails": self.fails,
                "poll": [list(m) for m in self.poll],
                "points": [[list(x), r] for x, r in self.points]}

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> TrustRegion:
        out = cls(state["centre"], state["rho"])
        out.best = None if state["best"] is None else float(state["best"])
        out.started = bool(state["started"])
        out.probes = int(state["probes"])
        # a checkpoint from before the poll has no failed steps counted and no poll under
        # way: it goes on as it would have until its next failed step
        out.fails = int(state.get("fails", 0))
        out.poll = [(int(i), int(s)) for i, s in state.get("poll", [])]
        out.points = [([float(v) for v in x], float(r)) for x, r in state["points"]]
        return out
