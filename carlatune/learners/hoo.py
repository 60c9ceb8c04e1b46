"""HOO (Bubeck et al. 2011; thesis 2.3.2, Alg 2.4), a baseline with the same interface.

A binary tree over the unit box; each node keeps a count, a mean reward and the optimistic
bound B. Each trial walks from the root to the most promising child until it leaves the
tree, draws the action uniformly in that node's cell, and adds the node. Cells are split in
half along their longest side (one parameter: plain halving). Only the nodes on the walked
path change their U and B values (Alg 2.4 lines 21-35), so updating just that path
bottom-up gives exactly the full backward pass of the algorithm in O(depth).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

from carlatune.learners.base import Bounds, Candidate
from carlatune.learners.box import BoxLearner
from carlatune.learners.options import Option, positive, unit_open
from carlatune.learners.pending import check_reward, check_told

HOO_OPTIONS: dict[str, Option] = {
    "v1": Option(1.0, positive, "a positive float", "v_1 of Alg 2.4 (Table 6.1)"),
    "rho": Option(0.5, unit_open, "a float in (0, 1)", "rho of Alg 2.4 (Table 6.1)"),
}

_INF = float("inf")


class HOO(BoxLearner):
    """Hierarchical optimistic optimization over the unit box of the parameters."""

    kind: ClassVar[str] = "hoo"
    OPTIONS: ClassVar[dict[str, Option]] = HOO_OPTIONS

    def __init__(self, bounds: Bounds, *, seed: int | None = None, **options: Any) -> None:
        super().__init__(bounds, seed=seed, **options)
        d = len(self.space)
        # node arrays; node 0 is the root (the whole box)
        self.lo: list[list[float]] = [[0.0] * d]
        self.hi: list[list[float]] = [[1.0] * d]
        self.depth = [0]
        self.parent = [-1]
        self.children: list[list[int]] = [[-1, -1]]
        self.count = [0]
        self.mean = [0.0]
        self.bound = [_INF]
        self.pending_path: list[int] | None = None

    def _child_cell(self, node: int, side: int) -> tuple[list[float], list[float]]:
        lo, hi = list(self.lo[node]), list(self.hi[node])
        axis = max(range(len(lo)), key=lambda j: hi[j] - lo[j])
        mid = 0.5 * (lo[axis] + hi[axis])
        if side == 0:
            hi[axis] = mid
        else:
            lo[axis] = mid
        return lo, hi

    def ask(self) -> Candidate:
        if self.pending is None:
            node, path = 0, [0]
            while True:
                kids = self.children[node]
                b = [self.bound[k] if k >= 0 else _INF for k in kids]
                side = 0 if b[0] > b[1] else 1 if b[0] < b[1] else int(self.rng.integers(2))
                if kids[side] < 0:
                    break
                node = kids[side]
                path.append(node)
            lo, hi = self._child_cell(node, side)
            unit = [a + float(self.rng.random()) * (c - a) for a, c in zip(lo, hi, strict=True)]
            self.pending_path = [*path, -(2 * node + side) - 1]  # the leaf to create
            self.pending_unit = unit
            self.pending = {n: self.space.from_unit(i, x)
                            for i, (n, x) in enumerate(zip(self.space.names, unit, strict=True))}
        return dict(self.pending)

    def tell(self, candidate: Mapping[str, float], reward: float) -> None:
        value = check_reward(self.kind, reward)
        check_told(self.kind, self.pending, candidate)
        assert self.pending_path is not None
        code = -self.pending_path[-1] - 1
        parent, side = code // 2, code % 2
        lo, hi = self._child_cell(parent, side)
        leaf = len(self.count)
        self.lo.append(lo)
        self.hi.append(hi)
        self.depth.append(self.depth[parent] + 1)
        self.parent.append(parent)
        self.children.append([-1, -1])
        self.count.append(0)
        self.mean.append(0.0)
        self.bound.append(_INF)
        self.children[parent][side] = leaf
        path = [*self.pending_path[:-1], leaf]
        self.trials += 1
        for node in path:
            self.count[node] += 1
            self.mean[node] += (value - self.mean[node]) / self.count[node]
        # the root's count: the rewards told (a failed trial adds no node and no count)
        k = self.count[0]
        v1, rho = self.options["v1"], self.options["rho"]
        for node in reversed(path):
            u = (self.mean[node] + math.sqrt(2.0 * math.log(k) / self.count[node])
                 + v1 * rho ** self.depth[node])
            kids = [self.bound[c] if c >= 0 else _INF for c in self.children[node]]
            self.bound[node] = min(u, max(kids))
        self.pending = None
        self.pending_path = None
        self.pending_unit = None

    def tell_failed(self, candidate: Mapping[str, float]) -> None:
        """A trial without a reward adds no node and changes no bound: the tree is the
        rewards' (the next ask walks to the same cell and draws another point in it)."""
        check_told(self.kind, self.pending, candidate)
        self.pending = None
        self.pending_path = None
        self.pending_unit = None
        self.trials += 1

    def recommend(self) -> Candidate:
        """Centre of the deepest node along the path of the most visited children."""
        node = 0
        while True:
            kids = [c for c in self.children[node] if c >= 0]
            if not kids:
                break
            node = max(kids, key=lambda c: self.count[c])
        unit = [0.5 * (a + b) for a, b in zip(self.lo[node], self.hi[node], strict=True)]
        return {n: self.space.from_unit(i, x)
                for i, (n, x) in enumerate(zip(self.space.names, unit, strict=True))}

    def param_bounds(self) -> dict[str, tuple[float, float]]:
        return self.space.bounds()

    def size(self) -> int:
        """Nodes in the tree (one per trial: HOO's memory grows without bound)."""
        return len(self.count)

    def state_dict(self) -> dict[str, Any]:
        return self.common_state(
            lo=self.lo, hi=self.hi, depth=self.depth, parent=self.parent,
            children=self.children, count=self.count, mean=self.mean,
            # JSON has no infinity: an unvisited bound travels as null
            bound=[None if math.isinf(b) else b for b in self.bound],
            pending_path=self.pending_path)

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> HOO:
        h = cls.restore_common(state)
        h.lo = [list(map(float, x)) for x in state["lo"]]
        h.hi = [list(map(float, x)) for x in state["hi"]]
        h.depth = list(map(int, state["depth"]))
        h.parent = list(map(int, state["parent"]))
        h.children = [list(map(int, c)) for c in state["children"]]
        h.count = list(map(int, state["count"]))
        h.mean = list(map(float, state["mean"]))
        h.bound = [_INF if b is None else float(b) for b in state["bound"]]
        h.pending_path = None if state["pending_path"] is None else list(state["pending_path"])
        return h
