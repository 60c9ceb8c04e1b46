"""The test functions of thesis section 6.1 (eq 6.1-6.11), each with its known optimum.

Every function is a reward on the unit interval (or square) that benchmarks and tests feed
to a learner. ``sample(u, rng, k)`` draws one (possibly noisy) reward for action ``u`` at
time step ``k``; ``expected(u, k)`` is its noise-free mean, from which ``maximum(k)`` and
``argmax(k)`` are taken. Conventions, as in the thesis:

- ``x ∪ y = x + y - xy`` (so a union of several terms is ``1 - prod(1 - x_i)``);
- ``B_{mu,S}(u) = exp(-(u - mu)^T S^-1 (u - mu) / 2)``, S a covariance (a variance in 1-D):
  ``B_{0.5,0.04}`` is a bell of standard deviation 0.2;
- ``rand(s)`` is a normal draw of standard deviation ``s``.

The maximum of the expectation is what Table 6.2's "difference between the global maximum
and the long-run average reward" is measured against. For the independent noisy terms of
rho10 the expectation of the union is the union of the expectations, and for rho11 it is
the pick-weighted mean of the bells.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from carlatune.errors import UsageError

Expected = Callable[[np.ndarray, int], np.ndarray]
Noise = Callable[[np.ndarray, np.random.Generator, int], float]


def union(*terms: np.ndarray) -> np.ndarray:
    """The thesis's probabilistic-or ``x ∪ y = x + y - xy`` folded over the terms."""
    out = np.zeros_like(np.asarray(terms[0], dtype=float))
    for t in terms:
        out = out + t - out * t
    return out


def bell(u: np.ndarray, mu: Sequence[float] | float, var: float) -> np.ndarray:
    """``B_{mu, var I}(u)`` for ``u`` of shape (..., d) or (...) when d = 1."""
    u = np.asarray(u, dtype=float)
    mu_arr = np.asarray(mu, dtype=float)
    d2 = (u - mu_arr) ** 2 if mu_arr.ndim == 0 else np.sum((u - mu_arr) ** 2, axis=-1)
    return np.asarray(np.exp(-0.5 * d2 / var))


@dataclass
class TestFunction:
    """One reward function on [0, 1]^dim with its noise-free expectation."""

    __test__ = False  # not a pytest class, despite the name

    name: str
    dim: int
    expected_fn: Expected
    noise_fn: Noise | None = None
    description: str = ""
    stationary: bool = True
    _optimum: tuple[float, np.ndarray] | None = field(default=None, repr=False)

    def expected(self, u: np.ndarray | Sequence[float] | float, k: int = 0) -> np.ndarray:
        """Noise-free mean reward of action(s) ``u`` (shape (..., dim), or (...) in 1-D)."""
        return self.expected_fn(np.asarray(u, dtype=float), k)

    def sample(self, u: np.ndarray | Sequence[float] | float, rng: np.random.Generator,
               k: int = 0) -> float:
        """One reward for action ``u`` at step ``k``, with the function's noise."""
        arr = np.asarray(u, dtype=float)
        if self.noise_fn is not None:
            return float(self.noise_fn(arr, rng, k))
        return float(self.expected_fn(arr, k))

    def _search(self, k: int) -> tuple[float, np.ndarray]:
        # A dense grid finds the basin, a bounded local search polishes it: the bells are
        # smooth, so this is exact to ~1e-9, far below what any table reports.
        n = 20001 if self.dim == 1 else 401
        axis = np.linspace(0.0, 1.0, n)
        if self.dim == 1:
            pts = axis
        else:
            g1, g2 = np.meshgrid(axis, axis, indexing="ij")
            pts = np.stack([g1.ravel(), g2.ravel()], axis=-1)
        vals = self.expected(pts, k)
        best = int(np.argmax(vals))
        x0 = np.atleast_1d(pts[best]).astype(float)

        def neg(x: np.ndarray) -> float:
            arg = x[0] if self.dim == 1 else x
            return -float(self.expected(arg, k))

        res = minimize(neg, x0, bounds=[(0.0, 1.0)] * self.dim, method="L-BFGS-B")
        if -res.fun >= vals[best]:
            return float(-res.fun), np.asarray(res.x, dtype=float)
        return float(vals[best]), x0

    def maximum(self, k: int = 0) -> float:
        """max over the domain of the expected reward (at step ``k`` if non-stationary)."""
        return self.optimum(k)[0]

    def argmax(self, k: int = 0) -> np.ndarray:
        """Where the expected reward is largest (shape (dim,))."""
        return self.optimum(k)[1]

    def optimum(self, k: int = 0) -> tuple[float, np.ndarray]:
        if not self.stationary:
            return self._search(k)
        if self._optimum is None:
            self._optimum = self._search(0)
        return self._optimum


def _noisy(base: Expected, scale: float, sd: float) -> tuple[Expected, Noise]:
    def expected(u: np.ndarray, k: int) -> np.ndarray:
        return scale * base(u, k)

    def noise(u: np.ndarray, rng: np.random.Generator, k: int) -> float:
        return float(scale * base(u, k)) + float(rng.normal(0.0, sd))

    return expected, noise


def _rho1(u: np.ndarray, k: int) -> np.ndarray:
    return bell(u, 0.5, 0.04)


def _rho2(u: np.ndarray, k: int) -> np.ndarray:
    return 0.9 * bell(u, 0.2, 1.0)


def _rho3(u: np.ndarray, k: int) -> np.ndarray:
    return union(0.9 * bell(u, 0.2, 0.16), bell(u, 0.9, 0.09))


def shift(k: int) -> float:
    """Delta of eq 6.8: the drift of rho1' (0 before step 800, 4/9 from step 3200 on)."""
    if k < 800:
        return 0.0
    if k < 3200:
        return ((k - 800) / 3600.0) ** 2
    return 4.0 / 9.0


def _rho1_shifted(u: np.ndarray, k: int) -> np.ndarray:
    return bell(u, 0.5 + shift(k), 0.04)


def _rho7(u: np.ndarray, k: int) -> np.ndarray:
    u1, u2 = u[..., 0], u[..., 1]
    return np.asarray(0.3125 * (1.0 + np.sin(9.0 * u1 * u2)) ** 2 * (u1 + u2) / 2.0)


_RHO8_CORNERS = ((0.1, 0.1), (0.1, 0.9), (0.9, 0.1), (0.9, 0.9))


def _rho8(u: np.ndarray, k: int) -> np.ndarray:
    # the bells live in (u1^2, u2): the game is deliberately not symmetric in its players
    v = np.stack([u[..., 0] ** 2, u[..., 1]], axis=-1)
    terms = [bell(v, (0.5, 0.5), 0.002)] + [0.7 * bell(v, c, 0.2) for c in _RHO8_CORNERS]
    return union(*terms)


def _build_fixed() -> dict[str, TestFunction]:
    e4, n4 = _noisy(_rho1, 0.9, 0.1)
    e5, n5 = _noisy(_rho2, 0.8, 0.1)
    e6, n6 = _noisy(_rho3, 0.9, 0.1)
    return {
        "rho1": TestFunction("rho1", 1, _rho1, description="B_{0.5,0.04} (eq 6.1)"),
        "rho2": TestFunction("rho2", 1, _rho2, description="0.9 B_{0.2,1}: flat (eq 6.2)"),
        "rho3": TestFunction("rho3", 1, _rho3,
                             description="0.9 B_{0.2,0.16} ∪ B_{0.9,0.09}: two maxima (eq 6.3)"),
        "rho4": TestFunction("rho4", 1, e4, n4, "0.9 rho1 + rand(0.1) (eq 6.4)"),
        "rho5": TestFunction("rho5", 1, e5, n5, "0.8 rho2 + rand(0.1) (eq 6.5)"),
        "rho6": TestFunction("rho6", 1, e6, n6, "0.9 rho3 + rand(0.1) (eq 6.6)"),
        "rho1'": TestFunction("rho1'", 1, _rho1_shifted,
                              description="B_{0.5+Delta(k),0.04}: drifts from k=800 (eq 6.8)",
                              stationary=False),
        "rho7": TestFunction("rho7", 2, _rho7,
                             description="0.3125 (1+sin 9u1u2)^2 (u1+u2)/2 (eq 6.9)"),
        "rho8": TestFunction("rho8", 2, _rho8,
                             description="narrow bell at (0.5,0.5) in (u1^2,u2) among four "
                                         "wide ones (eq 6.10)"),
    }


FIXED: dict[str, TestFunction] = _build_fixed()

#: the random families of eq 6.11 and section 6.1.2
RANDOM_KINDS = ("rho9", "rho10", "rho11", "rho12")


def fixed(name: str) -> TestFunction:
    """One of rho1-rho8 or rho1' by name."""
    try:
        return FIXED[name]
    except KeyError:
        from carlatune.names import suggest

        raise UsageError(f"unknown test function {name!r}{suggest(name, FIXED)}; "
                         f"known: {', '.join(FIXED)}") from None


def random_function(kind: str, rng: np.random.Generator) -> TestFunction:
    """One random function of ``kind`` (rho9-rho12) drawn as section 6.1.2 describes.

    Single-agent functions have 1 or 2 bells, the game rho12 between 1 and 6; each bell has
    its centre in [0,1]^d, its variance in [0.01, 1], an amplitude f in [0.5, 1], and (for the
    noisy rho10 and rho11) a reliability r in [0.75, 0.95].
    """
    if kind not in RANDOM_KINDS:
        from carlatune.names import suggest

        raise UsageError(f"unknown random test function {kind!r}{suggest(kind, RANDOM_KINDS)}")
    dim = 2 if kind == "rho12" else 1
    n = int(rng.integers(1, 7)) if dim == 2 else int(rng.integers(1, 3))
    mus = rng.uniform(0.0, 1.0, size=(n, dim))
    variances = rng.uniform(0.01, 1.0, size=n)
    amps = rng.uniform(0.5, 1.0, size=n)
    rel = rng.uniform(0.75, 0.95, size=n)

    def bells(u: np.ndarray) -> list[np.ndarray]:
        centres = [m[0] for m in mus] if dim == 1 else [tuple(m) for m in mus]
        return [amps[i] * bell(u, centres[i], float(variances[i])) for i in range(n)]

    desc = f"{n} bell(s): mu={np.round(mus, 3).tolist()}, var={np.round(variances, 3).tolist()}"
    if kind in ("rho9", "rho12"):
        def exp_union(u: np.ndarray, k: int) -> np.ndarray:
            return union(*bells(u))

        return TestFunction(kind, dim, exp_union, description=desc)
    if kind == "rho10":
        def exp10(u: np.ndarray, k: int) -> np.ndarray:
            return union(*[rel[i] * b for i, b in enumerate(bells(u))])

        def noise10(u: np.ndarray, g: np.random.Generator, k: int) -> float:
            terms = [rel[i] * b + g.normal(0.0, 1.0 - rel[i]) for i, b in enumerate(bells(u))]
            return float(union(*terms))

        return TestFunction(kind, dim, exp10, noise10, description=desc)
    weights = rel / rel.sum()

    def exp11(u: np.ndarray, k: int) -> np.ndarray:
        return np.asarray(sum(weights[i] * b for i, b in enumerate(bells(u))))

    def noise11(u: np.ndarray, g: np.random.Generator, k: int) -> float:
        i = int(g.choice(n, p=weights))
        return float(bells(u)[i])

    return TestFunction(kind, dim, exp11, noise11, description=desc)


def random_functions(kind: str, count: int, seed: int) -> list[TestFunction]:
    """``count`` random functions of ``kind``, reproducible from ``seed``."""
    rng = np.random.default_rng(seed)
    return [random_function(kind, rng) for _ in range(count)]


def known_maxima() -> dict[str, float]:
    """Closed-form maxima of the fixed functions that have one, for cross-checks."""
    return {"rho1": 1.0, "rho2": 0.9, "rho4": 0.9, "rho5": 0.72, "rho8": 1.0,
            "rho1'": 1.0}


__all__ = ["FIXED", "RANDOM_KINDS", "TestFunction", "bell", "fixed", "known_maxima",
           "random_function", "random_functions", "shift", "union"]

