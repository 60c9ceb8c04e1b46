"""The closed-form CARLA density: a true CDF, exact sampling, agreement with Howell's grid."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from carlatune.bench.grid_reference import GridCARLA
from carlatune.learners.automaton import _linear_draw
from carlatune.learners.mixture import Mixture

bells = st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(0.003, 0.5), st.floats(0.0, 0.6)),
                 min_size=0, max_size=40)


def build(spec: list[tuple[float, float, float]], **kw: int) -> Mixture:
    m = Mixture(**kw)
    for c, s, d in spec:
        m.add(c, s, d)
    return m


@settings(max_examples=60, deadline=None)
@given(bells, st.lists(st.floats(-0.5, 1.5), min_size=2, max_size=50))
def test_cdf_is_monotone_from_zero_to_one(spec: list[tuple[float, float, float]],
                                          xs: list[float]) -> None:
    m = build(spec)
    ends = m.cdf([0.0, 1.0])
    assert ends[0] == 0.0
    assert math.isclose(ends[1], 1.0, abs_tol=1e-12)
    grid = np.sort(np.asarray(xs))
    values = m.cdf(grid)
    assert np.all(np.diff(values) >= -1e-12)
    assert np.all((values >= 0.0) & (values <= 1.0))


@settings(max_examples=40, deadline=None)
@given(bells, st.integers(0, 2**32 - 1))
def test_samples_stay_in_bounds(spec: list[tuple[float, float, float]], seed: int) -> None:
    m = build(spec)
    rng = np.random.default_rng(seed)
    draws = [m.sample(rng) for _ in range(50)]
    assert all(0.0 <= u <= 1.0 for u in draws)


def test_large_sample_matches_the_density() -> None:
    m = build([(0.3, 0.05, 0.5), (0.95, 0.02, 0.4), (0.0, 0.1, 0.3), (0.6, 0.2, 0.2)])
    rng = np.random.default_rng(7)
    draws = np.array([m.sample(rng) for _ in range(5000)])
    result = stats.kstest(draws, lambda x: m.cdf(x))
    assert result.pvalue > 0.01
    # and the test has teeth: the same draws are not uniform
    assert stats.kstest(draws, "uniform").pvalue < 1e-6


def test_pdf_integrates_to_the_cdf() -> None:
    m = build([(0.2, 0.03, 0.5), (0.8, 0.1, 0.3)])
    x = np.linspace(0.0, 1.0, 20001)
    area = np.cumsum(m.pdf(x)) * (x[1] - x[0])
    assert np.max(np.abs(area - m.cdf(x))) < 2e-3


@settings(max_examples=15, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)), min_size=1, max_size=30),
       st.floats(0.02, 0.3))
def test_mixture_and_grid_reference_agree(steps: list[tuple[float, float]],
                                          spread: float) -> None:
    alpha = 0.5
    m = Mixture()
    g = GridCARLA(points=4001)
    for action, reward in steps:
        m.add(action, spread, reward * alpha * spread * math.sqrt(2 * math.pi))
        g.update(action, reward, alpha, spread)
    x = np.linspace(0.0, 1.0, 101)
    assert np.max(np.abs(m.cdf(x) - g.cdf(x))) < 1e-4


def test_folding_keeps_the_cdf_on_cell_edges() -> None:
    rng = np.random.default_rng(3)
    spec = [(float(c), 0.02 + 0.1 * float(s), 0.3) for c, s in rng.random((200, 2))]
    exact = build(spec)
    capped = build(spec, max_bells=32, cells=256)
    assert len(capped.centre) <= 32
    assert capped.folded + len(capped.centre) == 200
    edges = np.linspace(0.0, 1.0, 257)
    assert np.max(np.abs(exact.cdf(edges) - capped.cdf(edges))) < 1e-9
    mids = edges[:-1] + 0.5 / 256
    assert np.max(np.abs(exact.cdf(mids) - capped.cdf(mids))) < 5e-3


def test_rescaling_changes_no_probability() -> None:
    m = Mixture()
    for i in range(3000):  # large deltas: the running total overflows without rescaling
        m.add((i * 0.37) % 1.0, 0.05, 0.5)
    assert math.isfinite(m.total) and m.total < 1e151
    assert math.isclose(float(m.cdf([1.0])[0]), 1.0)
    assert 0.0 <= m.quantile(0.5) <= 1.0


def test_prefix_is_the_mixture_as_it_was() -> None:
    m = build([(0.2, 0.05, 0.4), (0.7, 0.05, 0.4)])
    before = m.cdf(np.linspace(0, 1, 11))
    m.add(0.9, 0.01, 0.5)
    assert np.allclose(m.cdf(np.linspace(0, 1, 11), upto=2), before, atol=1e-12)
    assert not np.allclose(m.cdf(np.linspace(0, 1, 11)), before, atol=1e-3)


def test_quantile_inverts_the_cdf() -> None:
    m = build([(0.4, 0.03, 0.5), (0.1, 0.2, 0.3)])
    for p in (0.05, 0.3, 0.5, 0.95):
        assert math.isclose(float(m.cdf([m.quantile(p)])[0]), p, abs_tol=1e-9)


@given(st.floats(0.0, 1.0), st.floats(0.01, 2.0))
def test_linear_draw_inverts_the_linear_cdf(t: float, slope: float) -> None:
    v = _linear_draw(t, slope)
    assert -1e-12 <= v <= 1 + 1e-12
    assert math.isclose(v + slope * (v * v - v) / 2.0, t, abs_tol=1e-9)
