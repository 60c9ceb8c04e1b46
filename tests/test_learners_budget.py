"""carla-budget (the default learner) and the loop's hints: warm start, reward-penalty,
the budget schedule, the recommendation; and the hints of ESCARLA."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from carlatune.bench.testfunctions import FIXED
from carlatune.errors import UsageError
from carlatune.learners import CARLA, ESCARLA, make_learner
from carlatune.learners.budget import BudgetCARLA

BOUNDS = {"kp": (0.0, 20.0)}


def asks(learner: Any, n: int, reward: float = 1.0) -> np.ndarray:
    """n draws from a policy that a constant reward leaves unchanged."""
    out = []
    for _ in range(n):
        c = learner.ask()
        out.append(c["kp"])
        learner.tell(c, reward)
    return np.asarray(out)


def test_warm_start_draws_near_the_baseline_only_when_hinted() -> None:
    warm = make_learner("carla-budget", BOUNDS, seed=0, hints={"baseline": {"kp": 15.0}})
    cold = make_learner("carla-budget", BOUNDS, seed=0)
    near_warm = np.mean(np.abs(asks(warm, 400) - 15.0) < 2.0)
    near_cold = np.mean(np.abs(asks(cold, 400) - 15.0) < 2.0)
    assert near_warm > 0.45 and near_cold < 0.3
    off = make_learner("carla-budget", BOUNDS, seed=0, warm_start=False,
                       hints={"baseline": {"kp": 15.0}})
    assert np.mean(np.abs(asks(off, 400) - 15.0) < 2.0) < 0.3


def test_warm_start_draws_every_parameter_near_the_baseline_together() -> None:
    """One coin for the agents: about warm_mass of the first trials lie near the baseline
    in all three gains at once (independent coins: the product of the three shares near
    it, about a quarter here), and each gain alone is drawn near its baseline value as
    often either way."""
    bounds = {"kp": (0.0, 1.0), "ki": (0.0, 1.0), "kd": (0.0, 1.0)}
    base = {"kp": 0.2, "ki": 0.5, "kd": 0.0}

    def first_draws(together: bool) -> np.ndarray:
        learner = make_learner("carla-budget", bounds, seed=0, warm_together=together,
                               hints={"baseline": base, "trials": 100})
        out = []
        for _ in range(1000):  # a constant reward leaves the policy as it is
            c = learner.ask()
            out.append([abs(c[n] - base[n]) < 0.15 for n in bounds])
            learner.tell(c, 1.0)
        return np.asarray(out)

    shared, independent = first_draws(True), first_draws(False)
    assert shared.all(axis=1).mean() > 0.45
    assert independent.all(axis=1).mean() < 0.3
    assert shared.mean(axis=0) == pytest.approx(independent.mean(axis=0), abs=0.08)


def test_before_any_trial_the_baseline_is_recommended() -> None:
    learner = make_learner("carla-budget", BOUNDS, seed=0, hints={"baseline": {"kp": 3.0}})
    assert learner.recommend() == {"kp": 3.0}


def test_faithful_carla_ignores_hints() -> None:
    plain = make_learner("carla", BOUNDS, seed=5)
    hinted = make_learner("carla", BOUNDS, seed=5, hints={"baseline": {"kp": 15.0},
                                                          "trials": 10})
    assert list(asks(plain, 30, 0.3)) == list(asks(hinted, 30, 0.3))


def _told(learner: BudgetCARLA, xs: list[float], rewards: list[float]) -> None:
    for x, r in zip(xs, rewards, strict=True):
        learner.pending = {"kp": x}
        learner.pending_unit = [x / 20.0]
        learner.tell({"kp": x}, r)


def test_reward_penalty_moves_density_away_from_a_bad_action() -> None:
    learner = BudgetCARLA(BOUNDS, seed=0, penalty=True)
    _told(learner, [2.0, 18.0, 6.0], [0.5, 0.6, 0.55])
    at = np.array([10.0])
    before = float(learner.density("kp", at)[0])
    _told(learner, [10.0], [0.0])            # far below the recent mean: a penalty
    after_bad = float(learner.density("kp", at)[0])
    assert after_bad < 0.9 * before
    _told(learner, [10.0], [2.0])            # far above it: a reward
    assert float(learner.density("kp", at)[0]) > 1.1 * after_bad
    # without the penalty (CARLA+'s update) a bad action adds nothing and loses nothing
    # of its own: its density only shrinks with the normalization, if at all
    plain = BudgetCARLA(BOUNDS, seed=0, penalty=False)
    _told(plain, [2.0, 18.0, 6.0], [0.5, 0.6, 0.55])
    b = float(plain.density("kp", at)[0])
    _told(plain, [10.0], [0.0])
    assert float(plain.density("kp", at)[0]) == pytest.approx(b, rel=1e-9)


def test_one_catastrophic_reward_does_not_flatten_the_signals_of_the_next_trials() -> None:
    """After a lost turn (-10 among costs of about -0.01) the next trials are still told
    apart: with the window's outliers clipped a better trial is reinforced and a worse one
    penalized; without, both look far better than the average the outlier drags down. The
    outlier itself is penalized in full either way."""
    def signals(clip: float | None) -> tuple[float, float, float]:
        learner = BudgetCARLA(BOUNDS, seed=0, clip_outliers=clip)
        for r in (-0.010, -0.012, -0.009, -0.011, -0.010, -0.012, -0.011):
            learner.signal(r)
        lost = learner.signal(-10.0)
        better, worse = learner.signal(-0.005), learner.signal(-0.020)
        assert lost is not None and better is not None and worse is not None
        return lost, better, worse

    lost, better, worse = signals(3.5)
    assert lost == -1.0 and better > 0.5 and worse < -0.5
    lost, better, worse = signals(None)
    assert lost < -0.9 and better > 0.0 and worse > 0.0 and better - worse < 0.05


def test_spreading_rate_follows_the_budget_hint() -> None:
    learner = make_learner("carla-budget", BOUNDS, seed=0, hints={"trials": 40})
    assert isinstance(learner, BudgetCARLA)
    assert learner.spread_now() == pytest.approx(0.2)
    asks(learner, 10)  # settle 0.25 of 40 trials: the floor is reached at trial 10
    assert learner.spread_now() == pytest.approx(learner.options["spread_end"], rel=0.15)
    longer = make_learner("carla-budget", BOUNDS, seed=0, hints={"trials": 400})
    assert isinstance(longer, BudgetCARLA)
    asks(longer, 10)
    assert longer.spread_now() > 0.1
    # spread_end equal to spread: the spreading rate stays where it starts, exactly
    fixed = BudgetCARLA(BOUNDS, seed=0, hints={"trials": 40}, spread=0.03, spread_end=0.03)
    asks(fixed, 30)
    assert fixed.spread_now() == 0.03


def test_a_larger_learning_rate_puts_a_larger_bell_at_a_good_action() -> None:
    def peak_after(**options: Any) -> float:
        learner = BudgetCARLA(BOUNDS, seed=3, **options)
        rewards = iter([0.0, 0.0, 0.0, 1.0])
        for _ in range(4):
            c = learner.ask()
            learner.tell(c, next(rewards))
        return float(learner.dens[0].max())
    # the same draws (same seed), the last trial told the best reward: the bell at it is
    # alpha's share, so the peak grows with the learning rate
    slow, fast = peak_after(), peak_after(alpha=1.9)
    assert fast > slow * 1.1


def test_bad_schedule_is_refused_by_name() -> None:
    with pytest.raises(UsageError, match="spread_end"):
        BudgetCARLA(BOUNDS, seed=0, spread=0.1, spread_end=0.2)
    with pytest.raises(UsageError, match="settle"):
        BudgetCARLA(BOUNDS, seed=0, settle=0.0)
    with pytest.raises(UsageError, match="'alpha' must be a float in"):
        BudgetCARLA(BOUNDS, seed=0, alpha=2.5)
    with pytest.raises(UsageError, match="the trials hint must be an integer"):
        make_learner("carla-budget", BOUNDS, seed=0, hints={"trials": 0})
    with pytest.raises(UsageError, match="baseline of 'kp' must be a number"):
        make_learner("carla-budget", BOUNDS, seed=0, hints={"baseline": {"kp": "fast"}})


def toy_reward(kp: float) -> float:
    """Best near kp 16, worse towards the bounds: the toy of the issue."""
    return float(np.exp(-0.5 * ((kp - 16.0) / 3.0) ** 2))


@pytest.mark.parametrize("kind", ["carla", "escarla"])
def test_after_15_trials_the_recommendation_is_no_worse_than_the_best_trial(kind: str) -> None:
    learner = make_learner(kind, {"kp": (0.1, 20.0)}, seed=3)
    best: tuple[float, float] = (0.0, -1.0)
    for _ in range(15):
        c = learner.ask()
        r = toy_reward(c["kp"])
        learner.tell(c, r)
        best = max(best, (c["kp"], r), key=lambda t: t[1])
    # still collecting rewards to standardize (Alg 5.3): the policy is flat, and its mode
    # would be the lower bound
    assert learner.recommend()["kp"] == pytest.approx(best[0])


def test_after_15_trials_the_recommendation_is_near_the_best_trial_over_seeds() -> None:
    """The default learner's recommendation after 15 trials of a 300-trial schedule is its
    densities' mode, which one seed can leave well below its best trial (half the seeds
    end more than 0.01 below it); over 40 seeds the typical gap is small."""
    gaps = []
    for seed in range(40):
        learner = make_learner("carla-budget", {"kp": (0.1, 20.0)}, seed=seed)
        best = -1.0
        for _ in range(15):
            c = learner.ask()
            r = toy_reward(c["kp"])
            learner.tell(c, r)
            best = max(best, r)
        gaps.append(best - toy_reward(learner.recommend()["kp"]))
    assert float(np.median(gaps)) < 0.02
    assert sum(g < 0.1 for g in gaps) >= 30


def test_recommends_the_mode_on_rho1() -> None:
    fn = FIXED["rho1"]
    learner = make_learner("carla-budget", {"u": (0.0, 1.0)}, seed=1, hints={"trials": 100})
    for _ in range(100):
        c = learner.ask()
        learner.tell(c, fn.sample(c["u"], np.random.default_rng(0)))
    assert abs(learner.recommend()["u"] - 0.5) < 0.05
    assert learner.convergence() > 0.8


def test_state_round_trip_keeps_hints_and_continues_exactly() -> None:
    hints = {"baseline": {"kp": 4.0}, "trials": 60}
    a = make_learner("carla-budget", BOUNDS, seed=9, hints=hints)
    asks(a, 5, 0.2)
    rng = np.random.default_rng(1)
    for _ in range(10):
        c = a.ask()
        a.tell(c, float(rng.random()))
    b = BudgetCARLA.from_state(json.loads(json.dumps(a.state_dict())))
    assert b.baseline == {"kp": 4.0} and b.budget == 60
    for _ in range(10):
        ca, cb = a.ask(), b.ask()
        assert ca == cb
        r = float(rng.random())
        a.tell(ca, r)
        b.tell(cb, r)
    assert a.recommend() == b.recommend()


def test_escarla_phase_length_from_the_budget_unless_given() -> None:
    two = {"a": (0.0, 1.0), "b": (0.0, 1.0)}
    hinted = make_learner("escarla", two, seed=0, hints={"trials": 150})
    given = make_learner("escarla", two, seed=0, hints={"trials": 150}, max_phase_trials=12)
    assert isinstance(hinted, ESCARLA) and isinstance(given, ESCARLA)
    assert hinted.options["max_phase_trials"] == 30          # 150 / (4 phases + 1)
    assert given.options["max_phase_trials"] == 12
    assert ESCARLA(two, seed=0).options["max_phase_trials"] is None


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 20.0), st.floats(-1e3, 1e3)), min_size=1,
                max_size=40))
def test_density_stays_positive_and_normalized(trials: list[tuple[float, float]]) -> None:
    learner = BudgetCARLA(BOUNDS, seed=0, hints={"trials": 20, "baseline": {"kp": 7.0}})
    _told(learner, [x for x, _ in trials], [r for _, r in trials])
    for f, w in zip(learner.dens, learner.warm, strict=True):
        assert np.all(f > 0) and float(f.mean()) == pytest.approx(1.0)
        # the warm bell's part: scaled with the density, never more than it
        assert np.all(w >= 0) and np.all(w <= f * (1 + 1e-9))
    x = np.linspace(0.0, 20.0, 20001)
    assert float(np.sum(learner.density("kp", x)) * (x[1] - x[0])) == pytest.approx(1.0,
                                                                                    abs=5e-3)
    lo, hi = BOUNDS["kp"]
    assert lo <= learner.recommend()["kp"] <= hi


def test_escarla_phase_too_short_to_learn_keeps_its_best_trial_not_a_bound() -> None:
    two = {"a": (0.0, 1.0), "b": (0.0, 1.0)}
    learner = ESCARLA(two, seed=2, max_phase_trials=10)   # shorter than the horizon of 20
    best: tuple[dict[str, float], float] = ({}, -1.0)
    for _ in range(10):
        c = learner.ask()
        r = float(np.exp(-((c["a"] - 0.7) ** 2 + (c["b"] - 0.4) ** 2) / 0.1))
        learner.tell(c, r)
        best = max(best, (c, r), key=lambda t: t[1])
    action = learner.phases()[0]["action"]
    assert action == pytest.approx(best[0])
    assert learner.recommend() == pytest.approx(best[0])


def test_a_failed_trial_is_penalized_in_full_and_kept_out_of_the_window() -> None:
    """tell_failed: the action loses density as the worst reward would make it (s = -1),
    the standardization window does not see the failure (it has no number), and a failed
    trial is never recommended as the best one."""
    learner = BudgetCARLA(BOUNDS, seed=0, hints={"trials": 40})
    _told(learner, [2.0, 18.0, 6.0], [0.5, 0.6, 0.55])
    window = list(learner.rewards.values)
    at = np.array([10.0])
    before = float(learner.density("kp", at)[0])
    learner.pending, learner.pending_unit = {"kp": 10.0}, [0.5]
    learner.tell_failed({"kp": 10.0})
    assert learner.rewards.values == window and learner.trials == 4
    assert float(learner.density("kp", at)[0]) < 0.5 * before
    assert [x for x, _ in learner.seen] == [[0.1], [0.9], [0.3]]
    # without the penalty, reward-inaction: a failure changes no density
    plain = BudgetCARLA(BOUNDS, seed=0, penalty=False)
    _told(plain, [2.0, 18.0, 6.0], [0.5, 0.6, 0.55])
    dens = plain.dens[0].copy()
    plain.pending, plain.pending_unit = {"kp": 10.0}, [0.5]
    plain.tell_failed({"kp": 10.0})
    assert np.array_equal(plain.dens[0], dens)


def test_carla_leaves_its_policy_as_it_is_after_a_failed_trial() -> None:
    learner = CARLA(BOUNDS, seed=0, standardize=False)
    asks(learner, 3, 0.5)
    c = learner.ask()
    cdf = learner.agents[0].mix.cdf(np.linspace(0.0, 1.0, 11))
    learner.tell_failed(c)
    assert np.array_equal(learner.agents[0].mix.cdf(np.linspace(0.0, 1.0, 11)), cdf)
    assert learner.trials == 4 and learner.best is not None and learner.best[1] == 0.5


def test_a_removed_option_is_refused_by_name() -> None:
    for name in ("schedule", "alpha_end", "budget", "cells", "check", "recommend",
                 "trials", "baseline"):
        with pytest.raises(UsageError, match=f"carla-budget: unknown option '{name}'"):
            BudgetCARLA(BOUNDS, seed=0, **{name: None})
