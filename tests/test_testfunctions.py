"""The thesis test functions (eq 6.1-6.11): shapes, known optima, noise, reproducibility."""

from __future__ import annotations

import math

import numpy as np
import pytest

from carlatune.bench.testfunctions import (
    FIXED,
    RANDOM_KINDS,
    fixed,
    known_maxima,
    random_functions,
    shift,
    union,
)
from carlatune.errors import UsageError


def test_union_is_the_probabilistic_or() -> None:
    assert union(np.array(0.5), np.array(0.5)) == pytest.approx(0.75)
    assert union(np.array(0.2), np.array(0.0)) == pytest.approx(0.2)
    assert union(np.array(1.0), np.array(0.3), np.array(0.9)) == pytest.approx(1.0)


@pytest.mark.parametrize("name, value", sorted(known_maxima().items()))
def test_numeric_optimum_matches_the_closed_form(name: str, value: float) -> None:
    assert FIXED[name].maximum() == pytest.approx(value, abs=1e-6)


def test_optima_lie_where_the_thesis_says() -> None:
    assert FIXED["rho1"].argmax() == pytest.approx([0.5], abs=1e-4)
    assert FIXED["rho2"].argmax() == pytest.approx([0.2], abs=1e-4)
    assert FIXED["rho3"].argmax() == pytest.approx([0.9], abs=1e-3)
    # rho8: the narrow bell at (0.5, 0.5) in (u1^2, u2), i.e. u = (0.71, 0.5) (Fig 6.6)
    assert FIXED["rho8"].argmax() == pytest.approx([math.sqrt(0.5), 0.5], abs=1e-3)
    # rho3 has a second, lower maximum near 0.2
    f = FIXED["rho3"]
    assert f.expected(0.2) > f.expected(0.5) < f.expected(0.9)


def test_rho1_prime_drifts_as_eq_6_8() -> None:
    assert shift(0) == 0.0 and shift(799) == 0.0
    assert shift(2000) == pytest.approx((1200 / 3600) ** 2)
    assert shift(3200) == shift(10**6) == pytest.approx(4 / 9)
    f = FIXED["rho1'"]
    assert f.argmax(5000) == pytest.approx([0.5 + 4 / 9], abs=1e-3)
    assert f.expected(0.5, 5000) < 0.3


def test_noisy_functions_have_the_expected_mean_and_spread() -> None:
    rng = np.random.default_rng(0)
    f = FIXED["rho4"]
    draws = np.array([f.sample(0.5, rng) for _ in range(4000)])
    assert draws.mean() == pytest.approx(0.9, abs=0.01)
    assert draws.std() == pytest.approx(0.1, abs=0.01)
    assert FIXED["rho1"].sample(0.5, rng) == 1.0  # deterministic ones are exact


@pytest.mark.parametrize("kind", RANDOM_KINDS)
def test_random_functions_are_reproducible_and_match_their_expectation(kind: str) -> None:
    a, b = random_functions(kind, 3, seed=5), random_functions(kind, 3, seed=5)
    assert [f.description for f in a] == [f.description for f in b]
    assert [f.description for f in random_functions(kind, 3, seed=6)] != \
        [f.description for f in a]
    f = a[0]
    u = np.full(f.dim, 0.4) if f.dim == 2 else 0.4
    rng = np.random.default_rng(1)
    draws = np.array([f.sample(u, rng) for _ in range(6000)])
    assert draws.mean() == pytest.approx(float(f.expected(u)), abs=0.02)
    assert 0.0 < f.maximum() <= 1.0 + 1e-9
    assert f.maximum() >= float(f.expected(u))


def test_unknown_function_names_suggest() -> None:
    with pytest.raises(UsageError, match="did you mean 'rho1'"):
        fixed("rh1")
    with pytest.raises(UsageError, match="did you mean 'rho12'"):
        random_functions("rho13", 1, seed=0)
