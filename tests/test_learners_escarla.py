"""ESCARLA: the exclusion map of Fig 5.4, phases, exclusions and the selected best phase."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from carlatune.learners import ESCARLA
from carlatune.learners.escarla import Agent
from carlatune.learners.exclusion import ExclusionMap

cuts = st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 0.4)), max_size=5)


def build(spec: list[tuple[float, float]]) -> ExclusionMap:
    m = ExclusionMap()
    for start, width in spec:
        m.exclude(start, start + width)
    return m


def test_figure_5_4_example() -> None:
    m = ExclusionMap()
    assert m.exclude(0.4, 0.7)
    assert math.isclose(m.forward(0.4 / 0.7 - 1e-12), 0.4, abs_tol=1e-9)  # [0,.4]->[0,4/7]
    assert math.isclose(m.forward(0.5), 0.35)
    assert math.isclose(m.forward(0.6), 0.7 + (0.6 - 4 / 7) * 0.7)
    assert m.forward(1.0) == 1.0 and m.forward(0.0) == 0.0


@settings(max_examples=80, deadline=None)
@given(cuts, st.floats(0.0, 1.0))
def test_exclusion_map_is_a_bijection_onto_the_rest(spec: list[tuple[float, float]],
                                                    v: float) -> None:
    m = build(spec)
    x = m.forward(v)
    assert any(a <= x <= b for a, b in m.pieces)
    assert math.isclose(m.inverse(x), v, abs_tol=1e-9)


@settings(max_examples=80, deadline=None)
@given(cuts)
def test_exclusion_map_keeps_proportions(spec: list[tuple[float, float]]) -> None:
    m = build(spec)
    total = sum(b - a for a, b in m.pieces)
    for a, b in m.pieces:
        # the virtual share of each remaining piece is its share of what remains
        share = m.inverse(b) - m.inverse(a)
        assert math.isclose(share, (b - a) / total, abs_tol=1e-9)


def test_exclusion_refuses_to_leave_nothing() -> None:
    m = ExclusionMap()
    assert not m.exclude(0.0, 0.995, keep=0.02)
    assert m.pieces == [(0.0, 1.0)]


def two_peaks(x: float) -> float:
    # a wide local maximum at 0.25 and a narrow better one at 0.8
    return 0.7 * math.exp(-((x - 0.25) / 0.12) ** 2) + math.exp(-((x - 0.8) / 0.04) ** 2)


def test_phases_exclude_the_converged_basin_and_keep_the_best() -> None:
    learner = ESCARLA({"x": (0.0, 10.0)}, seed=3, max_phases=3, max_phase_trials=1500)
    rng = np.random.default_rng(0)
    while learner.convergence() < 1.0 and learner.trials < 6000:
        c = learner.ask()
        learner.tell(c, two_peaks(c["x"] / 10.0) + 0.01 * float(rng.normal()))
    phases = learner.phases()
    assert len(phases) == 3
    json.dumps(phases, allow_nan=False)
    for p in phases[:-1]:
        lo, hi = p["interval"]["x"]
        assert 0.0 <= lo < p["action"]["x"] < hi <= 10.0
        assert p["excluded"]["x"] == [lo, hi]
    assert phases[-1]["excluded"]["x"] is None
    # a later phase explores outside what the first one cut out
    first_lo, first_hi = phases[0]["excluded"]["x"]
    assert any(not first_lo <= p["action"]["x"] <= first_hi for p in phases[1:])
    best = max(phases, key=lambda p: p["average_reward"])
    assert best["best"] and learner.recommend() == best["action"]
    assert abs(learner.recommend()["x"] - 8.0) < 0.5
    # once finished, it asks the selected joint action
    c = learner.ask()
    assert c == learner.recommend()
    learner.tell(c, 0.0)


def test_convergence_reaches_one_only_after_the_last_phase() -> None:
    learner = ESCARLA({"x": (0.0, 1.0)}, seed=1, max_phases=2, max_phase_trials=200)
    seen = []
    for _ in range(400):
        c = learner.ask()
        learner.tell(c, two_peaks(c["x"]))
        seen.append(learner.convergence())
    assert max(seen[:399]) < 1.0 and seen[-1] == 1.0
    assert all(0.0 <= s <= 1.0 for s in seen)


def test_marked_interval_survives_the_memory_cap() -> None:
    learner = ESCARLA({"x": (0.0, 1.0)}, seed=2, max_bells=64, max_phases=1,
                      max_phase_trials=600, cov_window=20)
    for _ in range(600):
        c = learner.ask()
        learner.tell(c, two_peaks(c["x"]))
    (phase,) = learner.phases()
    lo, hi = phase["interval"]["x"]
    assert 0.0 <= lo < hi <= 1.0
    assert len(learner.agents[0].carla.mix.centre) <= 64


def test_marked_interval_survives_a_long_phase() -> None:
    # Each update multiplies the mixture's running total, so the policy marked at an early
    # covariance maximum shrinks beside it until a rescale would push it out of double
    # precision (a NaN interval that ended the run); it must be taken before.
    learner = ESCARLA({"x": (0.0, 1.0)}, seed=3, alpha=2.0, max_phases=2, cov_window=20,
                      cov_after=0.0, max_phase_trials=100_000)
    agent = learner.agents[0]
    for _ in range(200):  # reward follows the action: the covariance peaks here
        c = learner.ask()
        learner.tell(c, c["x"])
    assert agent.mark is not None
    expected = agent.percentiles(agent.mark)
    for _ in range(3000):  # equal rewards: no new maximum, the total keeps growing
        c = learner.ask()
        learner.tell(c, 1.0)
    assert agent.mark is None and agent.interval is not None
    assert agent.marked_interval() == pytest.approx(expected, rel=1e-9)
    assert all(math.isfinite(v) for v in expected)


def converged_agent(rule: str, at: float, peak: tuple[float, float]) -> Agent:
    """An agent whose policy has converged at ``at`` while its covariance peaked when the
    policy's eq 5.41 interval was ``peak``."""
    agent = ESCARLA({"x": (0.0, 1.0)}, seed=0, interval_rule=rule).agents[0]
    for _ in range(200):
        agent.carla.mix.add(at, 0.01, 1.0)
    agent.mark, agent.interval = None, peak
    return agent


def test_peak_rule_keeps_the_interval_at_the_covariance_maximum() -> None:
    agent = converged_agent("peak", 0.1, (0.6, 0.9))
    assert agent.marked_interval() == (0.6, 0.9)


@pytest.mark.parametrize(("at", "peak", "expected"), [
    (0.1, (0.6, 0.9), (0.0, 0.3)),      # centred on 0.1, slid back inside [0, 1]
    (0.5, (0.0, 0.2), (0.4, 0.6)),      # centred, width kept
    (0.95, (0.1, 0.5), (0.6, 1.0)),     # slid back at the upper end
    (0.3, (0.2, 0.6), (0.2, 0.6)),      # already holds the converged action: unchanged
])
def test_moved_rule_centres_the_peak_interval_on_the_converged_action(
        at: float, peak: tuple[float, float], expected: tuple[float, float]) -> None:
    agent = converged_agent("moved", at, peak)
    assert agent.carla.mix.mode() == pytest.approx(at, abs=0.005)
    assert agent.marked_interval() == pytest.approx(expected, abs=0.006)
