"""A local quadratic model of the rewards: where the default learner's model draws go.

The trials told so far nearest a centre (the densities' modes) are fitted by least
squares with a quadratic in unit coordinates, ``r ~ c + g.x + x'Hx/2``. Where ``H`` is
negative definite the step is to the fitted maximum, else (a saddle or a valley: the fit
has no maximum) the whole limit along the fitted gradient's direction; the limit is
``radius``, or the farthest neighbour's distance from the centre if that is shorter (the
fit says nothing beyond its points). Either step is the same for rewards scaled by any
positive factor or shifted by any constant. A fit that explains less than ``MIN_FIT`` of
the neighbours' spread (their coefficient of determination) proposes nothing: on a noisy
reward the quadratic follows the noise, and the learner's densities are the better guide
there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

#: neighbours per coefficient of the quadratic (10 in 3-D: 30 trials)
PER_COEFFICIENT = 3
#: least coefficient of determination of the fit for it to propose a step
MIN_FIT = 0.5


def coefficients(dim: int) -> int:
    """The quadratic's coefficients in ``dim`` dimensions: constant, linear, and the upper
    triangle of the Hessian."""
    return 1 + dim + dim * (dim + 1) // 2


def neighbours_needed(dim: int) -> int:
    return PER_COEFFICIENT * coefficients(dim)


def quadratic_step(xs: Sequence[Sequence[float]], rewards: Sequence[float],
                   centre: Sequence[float], radius: float) -> NDArray[np.float64] | None:
    """The model's step from ``centre`` (unit coordinates), or None: fewer trials than
    :func:`neighbours_needed`, rewards all equal, or a fit below :data:`MIN_FIT` (one
    catastrophic trial among the neighbours is such a fit: the densities decide then)."""
    c = np.asarray(centre, dtype=float)
    dim = c.size
    k = neighbours_needed(dim)
    if len(xs) < k:
        return None
    pts = np.asarray(xs, dtype=float)
    ys = np.asarray(rewards, dtype=float)
    dist = np.linalg.norm(pts - c, axis=1)
    near = np.argsort(dist, kind="stable")[:k]
    x, y = pts[near] - c, ys[near]
    reach = float(dist[near].max())
    y = y - y.mean()
    spread = float(y @ y)
    if spread <= 1e-300:
        return None
    pairs = [(i, j) for i in range(dim) for j in range(i, dim)]
    design = np.column_stack([np.ones(k), x] + [x[:, i] * x[:, j] for i, j in pairs])
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    residual = y - design @ coef
    if 1.0 - float(residual @ residual) / spread < MIN_FIT:
        return None
    g = coef[1:1 + dim]
    h = np.zeros((dim, dim))
    for (i, j), v in zip(pairs, coef[1 + dim:], strict=True):
        if i == j:
            h[i, i] = 2.0 * v
        else:
            h[i, j] = h[j, i] = v
    limit = min(radius, reach)
    if np.all(np.linalg.eigvalsh(h) < 0.0):
        step = -np.linalg.solve(h, g)
        length = float(np.linalg.norm(step))
        if length > limit:
            step = step * (limit / length)
        return np.asarray(step, dtype=float)
    # No maximum: the full limit along the gradient's direction. The gradient's own length
    # is in reward units per unit coordinate, so stepping it would make the step depend on
    # how the reward is scaled; its direction does not.
    slope = float(np.linalg.norm(g))
    if slope <= 0.0:
        return None
    return np.asarray(g * (limit / slope), dtype=float)
