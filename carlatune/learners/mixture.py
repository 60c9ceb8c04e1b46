"""CARLA's policy in closed form: a piecewise-constant base plus truncated Gaussian bells.

Eq 5.10/5.11 make the PDF after k updates exactly the initial uniform plus k bells
truncated to [0, 1]. The bell added at step k takes the share ``delta*Z / (1 + delta*Z)``
of the mass, Z being its mass inside [0, 1]; all older components shrink together. So the
*unnormalized* weights are append-only (each new weight is ``delta*Z`` times the running
total) and their prefix sums give sampling by binary search: O(log k) per draw, O(1) per
update. The running total grows geometrically; it is rescaled with everything else when it
gets large, which changes no probability.

The base starts as the uniform density (one mass spread evenly over ``cells`` cells). With a
memory cap, the oldest bells are folded into the base: each cell receives the exact mass the
bell puts in it (a CDF difference), so the CDF stays exact on the cell edges and the only
change is the shape of the folded mass inside a cell. Its effect on accuracy is measured by
``carlatune bench learners``.

Everything is on the unit interval; :class:`carlatune.learners.space.Space` maps units.
"""

from __future__ import annotations

import bisect
import math
from array import array
from collections.abc import Mapping, Sequence
from statistics import NormalDist
from typing import Any

import numpy as np
from scipy.optimize import brentq
from scipy.special import ndtr

_SQRT2 = math.sqrt(2.0)
_INV = NormalDist().inv_cdf
_RESCALE_AT = 1e150
# A prefix whose total has fallen this far below the running total (1e150 at most) can be
# pushed out of double precision by the next rescale (a factor of about 1e-150).
_FADING = 1e-100
_TINY = 1e-300


def _phi(x: float) -> float:
    return 0.5 * math.erfc(-x / _SQRT2)


def _np(values: array[float], n: int) -> np.ndarray:
    # a copy, not a view: a live view would forbid the array from growing
    return np.frombuffer(values, dtype=float, count=n).copy()


class Mixture:
    """An exact CARLA density on [0, 1]: base histogram plus weighted truncated normals."""

    def __init__(self, cells: int = 2048, max_bells: int | None = None) -> None:
        if max_bells is not None and max_bells < 2:
            raise ValueError("max_bells must be at least 2")
        self.cells = cells
        self.max_bells = max_bells
        # cumulative base mass at the cell edges (cells + 1 values, first 0)
        self.base = np.linspace(0.0, 1.0, cells + 1)
        self.centre = array("d")
        self.width = array("d")
        self.low_tail = array("d")    # Phi((0 - c)/s): mass of the full bell left of 0
        self.high_tail = array("d")   # 1 - Phi((1 - c)/s), computed without cancellation
        self.cum = array("d")         # base mass + prefix sums of the bell weights
        self.folded = 0               # bells folded into the base so far (global index)

    # -- size and totals -------------------------------------------------------------------

    @property
    def added(self) -> int:
        """Bells added since the start (folded ones included)."""
        return self.folded + len(self.centre)

    @property
    def base_mass(self) -> float:
        return float(self.base[-1])

    @property
    def total(self) -> float:
        return self.cum[-1] if self.cum else self.base_mass

    def _prefix_total(self, upto: int | None) -> tuple[int, float]:
        n = len(self.centre) if upto is None else upto - self.folded
        if n < 0 or n > len(self.centre):
            raise ValueError(f"prefix {upto} is not available (folded {self.folded}, "
                             f"stored {len(self.centre)})")
        return n, (self.cum[n - 1] if n else self.base_mass)

    # -- update ----------------------------------------------------------------------------

    def add(self, centre: float, width: float, delta: float) -> None:
        """Eq 5.10/5.11: add the bell N(centre, width) truncated to [0,1] with factor delta."""
        if delta <= 0.0:
            return
        low = _phi(-centre / width)
        high = _phi(-(1.0 - centre) / width)
        inside = 1.0 - low - high
        total = self.total
        weight = total * delta * inside
        self.centre.append(centre)
        self.width.append(width)
        self.low_tail.append(low)
        self.high_tail.append(high)
        self.cum.append(total + weight)
        if self.cum[-1] > _RESCALE_AT:
            self._rescale()
        if self.max_bells is not None and len(self.centre) > self.max_bells:
            self.fold(len(self.centre) - self.max_bells // 2)

    def _rescale(self) -> None:
        scale = 1.0 / self.total
        self.base *= scale
        self.cum = array("d", (c * scale for c in self.cum))

    def fold_horizon(self) -> int:
        """Global index below which the next compaction would fold bells (for callers that
        need an older prefix of the mixture before it disappears)."""
        if self.max_bells is None or len(self.centre) < self.max_bells:
            return self.folded
        return self.folded + len(self.centre) + 1 - self.max_bells // 2

    def prefix_fading(self, upto: int) -> bool:
        """Whether the next update may leave the mixture as it was after ``upto`` bells
        unrepresentable: its total then falls below double precision in a rescale (each
        update multiplies the running total, so an old prefix shrinks geometrically beside
        it), or the memory cap folds it away."""
        if upto < self.fold_horizon():
            return True
        _, total = self._prefix_total(upto)
        return total < _FADING

    def fold(self, n: int) -> None:
        """Fold the ``n`` oldest bells into the base, cell by cell, with their exact mass."""
        n = min(n, len(self.centre))
        if n <= 0:
            return
        cells = self.cells
        c, s = _np(self.centre, n), _np(self.width, n)
        lo, hi = _np(self.low_tail, n), _np(self.high_tail, n)
        cum = _np(self.cum, n)
        weights = cum - np.concatenate(([self.base_mass], cum[:-1]))
        mass = np.zeros(cells)
        # A bell only touches the cells within a few widths of its centre: evaluate it there
        # (+-7 widths, mass beyond < 3e-12) and put the sliver outside into the end cells,
        # so each folded bell gives exactly its weight. Bells are grouped by width so that
        # each group's window is about as wide as its bells need.
        order = np.argsort(s, kind="stable")
        for start in range(0, n, 256):
            sel = order[start:start + 256]
            cc, ss, ww = c[sel], s[sel], weights[sel]
            half = math.ceil(7.0 * float(ss.max()) * cells) + 1
            m = min(cells, 2 * half)
            first = np.clip(np.floor(cc * cells).astype(int) - half, 0, cells - m)
            idx = first[:, None] + np.arange(m + 1)[None, :]
            z = (idx / cells - cc[:, None]) / ss[:, None]
            frac = (ndtr(z) - lo[sel, None]) / (1.0 - lo[sel, None] - hi[sel, None])
            frac = np.clip(frac, 0.0, 1.0)
            frac[:, 0] = 0.0
            frac[:, -1] = 1.0
            mass += np.bincount(idx[:, :-1].ravel(), minlength=cells,
                                weights=(ww[:, None] * np.diff(frac, axis=1)).ravel())
        added = np.concatenate(([0.0], np.cumsum(mass)))
        new_base = self.base + added
        # the folded mass is known exactly (the prefix sum); keep the totals consistent
        target = float(cum[-1])
        new_base *= target / new_base[-1]
        new_base[0] = 0.0
        self.base = np.maximum.accumulate(new_base)
        for arr in (self.centre, self.width, self.low_tail, self.high_tail, self.cum):
            del arr[:n]
        self.folded += n

    # -- sampling --------------------------------------------------------------------------

    def sample(self, rng: np.random.Generator) -> float:
        """One draw: pick a component by its weight (binary search), then draw inside it."""
        v = rng.random() * self.total
        t = rng.random()
        if v < self.base_mass:
            cell = int(np.searchsorted(self.base, v, side="right")) - 1
            cell = min(max(cell, 0), self.cells - 1)
            return (cell + t) / self.cells
        i = bisect.bisect_right(self.cum, v)
        i = min(i, len(self.cum) - 1)
        return self._draw_bell(i, t)

    def _draw_bell(self, i: int, t: float) -> float:
        low, high = self.low_tail[i], self.high_tail[i]
        inside = 1.0 - low - high
        p = low + t * inside
        # invert from the nearer tail so that narrow bells near an edge keep their precision
        x = _INV(max(p, _TINY)) if p < 0.5 else -_INV(max(high + (1.0 - t) * inside, _TINY))
        u = self.centre[i] + self.width[i] * x
        return min(1.0, max(0.0, u))

    # -- evaluation (not in the hot path) --------------------------------------------------

    def _arrays(self, n: int) -> tuple[np.ndarray, ...]:
        c, s = _np(self.centre, n), _np(self.width, n)
        lo, hi = _np(self.low_tail, n), _np(self.high_tail, n)
        cum = _np(self.cum, n)
        w = cum - np.concatenate(([self.base_mass], cum[:-1])) if n else cum
        return c, s, lo, hi, w

    def cdf(self, x: np.ndarray | Sequence[float] | float,
            upto: int | None = None) -> np.ndarray:
        """F(x); ``upto`` evaluates the mixture as it was after ``upto`` bells (global)."""
        xs = np.clip(np.atleast_1d(np.asarray(x, dtype=float)), 0.0, 1.0)
        n, total = self._prefix_total(upto)
        edges = np.linspace(0.0, 1.0, self.cells + 1)
        out = np.interp(xs, edges, self.base)
        c, s, lo, hi, w = self._arrays(n)
        for start in range(0, n, 512):
            sl = slice(start, start + 512)
            z = (xs[None, :] - c[sl, None]) / s[sl, None]
            frac = (ndtr(z) - lo[sl, None]) / (1.0 - lo[sl, None] - hi[sl, None])
            out = out + (w[sl, None] * np.clip(frac, 0.0, 1.0)).sum(axis=0)
        out = np.clip(out / total, 0.0, 1.0)
        # exact at the ends, whatever the rounding of the tail differences
        return np.asarray(np.where(xs <= 0.0, 0.0, np.where(xs >= 1.0, 1.0, out)))

    def pdf(self, x: np.ndarray | Sequence[float] | float,
            upto: int | None = None) -> np.ndarray:
        xs = np.atleast_1d(np.asarray(x, dtype=float))
        n, total = self._prefix_total(upto)
        cell = np.clip((xs * self.cells).astype(int), 0, self.cells - 1)
        out = np.diff(self.base)[cell] * self.cells
        c, s, lo, hi, w = self._arrays(n)
        for start in range(0, n, 512):
            sl = slice(start, start + 512)
            z = (xs[None, :] - c[sl, None]) / s[sl, None]
            dens = np.exp(-0.5 * z * z) / (math.sqrt(2 * math.pi) * s[sl, None])
            dens = dens / (1.0 - lo[sl, None] - hi[sl, None])
            out = out + (w[sl, None] * dens).sum(axis=0)
        inside = (xs >= 0.0) & (xs <= 1.0)
        return np.asarray(np.where(inside, out / total, 0.0))

    def quantile(self, p: float, upto: int | None = None) -> float:
        """F^-1(p) by bracketing on the exact CDF (used for percentiles and biased draws)."""
        if p <= 0.0:
            return 0.0
        if p >= 1.0:
            return 1.0
        return float(brentq(lambda x: float(self.cdf(x, upto)[0]) - p, 0.0, 1.0,
                            xtol=1e-12, rtol=1e-12))

    def mode(self, upto: int | None = None) -> float:
        """The most probable action: the density's peak among recent bell centres and a grid."""
        n, _ = self._prefix_total(upto)
        recent = _np(self.centre, n)[max(0, n - 256):]
        cand = np.concatenate((np.linspace(0.0, 1.0, 65), recent))
        dens = self.pdf(cand, upto)
        return float(cand[int(np.argmax(dens))])

    def peak(self) -> float:
        """The density's largest value (1 for the uniform): a measure of flatness."""
        n, _ = self._prefix_total(None)
        recent = _np(self.centre, n)[max(0, n - 256):]
        cand = np.concatenate((np.linspace(0.0, 1.0, 257), recent))
        return float(self.pdf(cand).max())

    # -- state -----------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return {"cells": self.cells, "max_bells": self.max_bells, "folded": self.folded,
                "base": self.base.tolist(), "centre": self.centre.tolist(),
                "width": self.width.tolist(), "low_tail": self.low_tail.tolist(),
                "high_tail": self.high_tail.tolist(), "cum": self.cum.tolist()}

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> Mixture:
        m = cls(int(state["cells"]), state["max_bells"])
        m.folded = int(state["folded"])
        m.base = np.asarray(state["base"], dtype=float)
        m.centre = array("d", state["centre"])
        m.width = array("d", state["width"])
        m.low_tail = array("d", state["low_tail"])
        m.high_tail = array("d", state["high_tail"])
        m.cum = array("d", state["cum"])
        return m
