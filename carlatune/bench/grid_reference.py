"""Howell's original CARLA (Alg 2.5) on a fine grid with numerical integration.

The reference the closed form is checked against (same distribution) and timed against:
the density lives on ``points`` grid values; each update adds the bell, integrates the
density (trapezoid rule) to renormalize, and each draw integrates it again into a CDF and
inverts it by interpolation. O(points) per step whatever the number of updates.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import cumulative_trapezoid, trapezoid


class GridCARLA:
    """The PDF of eq 2.7 sampled on a grid of [0, 1]."""

    def __init__(self, points: int = 1000) -> None:
        self.x = np.linspace(0.0, 1.0, points)
        self.f = np.ones(points)

    def update(self, action: float, reward: float, alpha: float, spread: float) -> None:
        """Eq 2.7: add ``reward * alpha * exp(-(u - action)^2 / (2 spread^2))``, renormalize."""
        bump = max(0.0, reward) * alpha * np.exp(-0.5 * ((self.x - action) / spread) ** 2)
        g = self.f + bump
        self.f = g / trapezoid(g, self.x)

    def cdf(self, u: np.ndarray | float) -> np.ndarray:
        c = cumulative_trapezoid(self.f, self.x, initial=0.0)
        return np.asarray(np.interp(u, self.x, c / c[-1]))

    def sample(self, rng: np.random.Generator) -> float:
        c = cumulative_trapezoid(self.f, self.x, initial=0.0)
        return float(np.interp(rng.random() * c[-1], c, self.x))

    def pdf(self, u: np.ndarray | float) -> np.ndarray:
        return np.asarray(np.interp(u, self.x, self.f))
