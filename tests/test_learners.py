"""The ask/tell learners: API contract, clear errors, exact resume, seeded convergence."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from carlatune.bench.testfunctions import FIXED
from carlatune.errors import UsageError
from carlatune.learners import (
    CALA,
    CARLA,
    ESCARLA,
    HOO,
    LEARNERS,
    Learner,
    learner_class,
    learner_from_state,
    make_learner,
)
from carlatune.learners.automaton import CARLA_OPTIONS, Automaton
from carlatune.learners.options import resolve

BOUNDS = {"kp": (0.5, 40.0), "ti": (1.0, 300.0)}


def reward_of(c: dict[str, float]) -> float:
    # a smooth bowl in engineering units, maximum at kp = 12, ti = 90
    return math.exp(-((c["kp"] - 12.0) / 8.0) ** 2 - ((c["ti"] - 90.0) / 60.0) ** 2)


def run(learner: Learner, trials: int, fn: Any = reward_of) -> list[dict[str, float]]:
    asked = []
    for _ in range(trials):
        c = learner.ask()
        asked.append(c)
        learner.tell(c, fn(c))
    return asked


@pytest.mark.parametrize("kind", sorted(LEARNERS))
def test_candidates_are_in_engineering_bounds(kind: str) -> None:
    learner = make_learner(kind, BOUNDS, seed=0)
    for c in run(learner, 60):
        assert set(c) == set(BOUNDS)
        for name, (lo, hi) in BOUNDS.items():
            assert lo <= c[name] <= hi
    rec = learner.recommend()
    assert set(rec) == set(BOUNDS)
    assert all(BOUNDS[n][0] <= v <= BOUNDS[n][1] for n, v in rec.items())
    assert 0.0 <= learner.convergence() <= 1.0


@pytest.mark.parametrize("kind", sorted(LEARNERS))
def test_state_round_trip_continues_identically(kind: str) -> None:
    original = make_learner(kind, BOUNDS, seed=11)
    run(original, 75)
    pending = original.ask()  # resume with an ask outstanding, too
    state = json.loads(json.dumps(original.state_dict(), allow_nan=False))
    resumed = learner_from_state(state)
    assert type(resumed) is learner_class(kind)
    assert resumed.ask() == pending
    original.tell(pending, reward_of(pending))
    resumed.tell(pending, reward_of(pending))
    assert run(original, 40) == run(resumed, 40)
    assert original.recommend() == resumed.recommend()


@pytest.mark.parametrize("kind", sorted(LEARNERS))
def test_different_seeds_draw_differently(kind: str) -> None:
    assert run(make_learner(kind, BOUNDS, seed=1), 5) != run(make_learner(kind, BOUNDS, seed=2), 5)


def test_ask_is_idempotent_until_told() -> None:
    learner = CARLA(BOUNDS, seed=0)
    assert learner.ask() == learner.ask()


@pytest.mark.parametrize("bounds, culprit", [
    ({}, "at least one"),
    ({"kp": (5.0, 1.0)}, "'kp'"),
    ({"kp": (1.0, 1.0)}, "'kp'"),
    ({"kp": (0.0, math.inf)}, "finite"),
    ({"ti": (0.0,)}, "'ti'"),
])
def test_bad_bounds_name_the_parameter(bounds: dict[str, Any], culprit: str) -> None:
    for kind in LEARNERS:
        with pytest.raises(UsageError, match=culprit):
            make_learner(kind, bounds, seed=0)


def test_unknown_option_and_kind_suggest_a_name() -> None:
    with pytest.raises(UsageError, match="did you mean 'alpha'"):
        make_learner("carla", BOUNDS, seed=0, alhpa=0.2)
    with pytest.raises(UsageError, match="did you mean 'conv_stp'"):
        ESCARLA(BOUNDS, conv_stop=0.9)
    with pytest.raises(UsageError, match="did you mean 'escarla'"):
        make_learner("escarl", BOUNDS, seed=0)
    with pytest.raises(UsageError, match="'alpha' must be a positive float"):
        CARLA(BOUNDS, alpha=-1.0)
    with pytest.raises(ValueError, match="'bias'"):  # UsageError is a ValueError
        CARLA(BOUNDS, bias="sideways")


@pytest.mark.parametrize("kind", sorted(LEARNERS))
def test_bad_tells_are_refused_by_name(kind: str) -> None:
    learner = make_learner(kind, BOUNDS, seed=0)
    with pytest.raises(UsageError, match="without a pending ask"):
        learner.tell({"kp": 1.0, "ti": 2.0}, 0.5)
    c = learner.ask()
    with pytest.raises(UsageError, match="finite"):
        learner.tell(c, float("nan"))
    with pytest.raises(UsageError, match=r"'kp'.*was not asked"):
        learner.tell({**c, "kp": c["kp"] + 1.0}, 0.5)
    with pytest.raises(UsageError, match="lacks parameter 'ti'"):
        learner.tell({"kp": c["kp"]}, 0.5)
    with pytest.raises(UsageError, match="unknown parameter 'kd'"):
        learner.tell({**c, "kd": 1.0}, 0.5)
    learner.tell(c, 0.5)  # the refused tells changed nothing: the right one still works


@pytest.mark.parametrize("kind", sorted(LEARNERS))
def test_penalty_rewards_of_failed_trials_are_survived(kind: str) -> None:
    learner = make_learner(kind, BOUNDS, seed=4)
    for i in range(120):
        c = learner.ask()
        learner.tell(c, -1e6 if i % 7 == 0 else reward_of(c))
    assert all(math.isfinite(v) for v in learner.recommend().values())


def test_state_refuses_other_kinds() -> None:
    with pytest.raises(UsageError, match="expected a 'carla' state"):
        CARLA.from_state(HOO(BOUNDS, seed=0).state_dict())
    with pytest.raises(UsageError, match="unknown learner"):
        learner_from_state({"kind": "nope"})


def expected_tail(kind: str, fn_name: str, trials: int, seed: int, **opts: Any) -> float:
    f = FIXED[fn_name]
    learner = make_learner(kind, {"x": (0.0, 1.0)}, seed=seed, **opts)
    rng = np.random.default_rng(seed + 100)
    values = []
    for k in range(trials):
        c = learner.ask()
        learner.tell(c, f.sample(c["x"], rng, k))
        values.append(float(f.expected(c["x"], k)))
    return float(np.mean(values[-500:]))


@pytest.mark.parametrize("fn_name, threshold", [("rho1", 0.95), ("rho2", 0.88), ("rho3", 0.97)])
def test_carla_plus_converges_on_rho1_to_rho3(fn_name: str, threshold: float) -> None:
    assert expected_tail("carla", fn_name, 4000, seed=0) > threshold


def test_standardization_and_adaptive_spread_beat_the_original_on_rho2() -> None:
    plus = expected_tail("carla", "rho2", 3000, seed=1)
    original = expected_tail("carla", "rho2", 3000, seed=1, adaptive_spread=False,
                             standardize=False)
    assert plus > original + 0.02


def test_baselines_learn_rho1() -> None:
    assert expected_tail("cala", "rho1", 3000, seed=0) > 0.9
    assert expected_tail("hoo", "rho1", 3000, seed=0, v1=3.9187, rho=0.5359) > 0.8


def test_original_carla_ignores_negative_rewards() -> None:
    a = Automaton(resolve("carla", CARLA_OPTIONS, {"adaptive_spread": False,
                                                    "standardize": False}))
    a.update(0.3, -5.0)
    assert a.mix.added == 0
    a.update(0.3, 0.5)
    assert a.mix.added == 1


def test_standardization_collects_a_horizon_first() -> None:
    a = Automaton(resolve("carla", CARLA_OPTIONS, {"horizon": 5}))
    for i in range(4):
        a.update(0.5, float(i))
    assert a.mix.added == 0
    a.update(0.5, 100.0)  # far above the recent mean: a strong reinforcement
    assert a.mix.added == 1
    assert a.last_scaled > 1.0
    a.update(0.5, -100.0)  # far below: clipped at zero, nothing added
    assert a.last_scaled == 0.0 and a.mix.added == 1


def test_spread_floor_holds_and_bias_pushes_upward() -> None:
    opts = {"spread_min": 0.05, "window": 10}
    rng_f = np.random.default_rng(0)

    def settle(bias: str | None) -> list[float]:
        a = Automaton(resolve("carla", CARLA_OPTIONS, {**opts, "bias": bias}))
        rng = np.random.default_rng(1)
        for _ in range(600):
            u = a.sample(rng)
            a.update(u, math.exp(-((u - 0.5) / 0.1) ** 2) + 0.01 * float(rng_f.normal()))
        assert a.spread_now() >= 0.05
        return [a.sample(rng) for _ in range(400)]

    plain, up, down = settle(None), settle("up"), settle("down")
    assert np.mean(up) > np.mean(plain) > np.mean(down)


def test_carla_team_has_one_automaton_per_parameter() -> None:
    learner = CARLA(BOUNDS, seed=0)
    assert len(learner.agents) == 2
    run(learner, 50)
    assert learner.agents[0].mix.added == learner.agents[1].mix.added > 0
    assert learner.agents[0].mix.centre != learner.agents[1].mix.centre


def test_cala_alternates_mean_and_sample() -> None:
    learner = CALA({"x": (0.0, 1.0)}, seed=0, mu0=0.5)
    first = learner.ask()
    assert first == {"x": 0.5}
    learner.tell(first, 0.2)
    second = learner.ask()
    assert second != first
    learner.tell(second, 0.9)
    assert learner.mu[0] != 0.5  # updated only after the pair


def test_hoo_grows_one_node_per_trial() -> None:
    learner = HOO(BOUNDS, seed=0)
    run(learner, 30)
    assert learner.size() == 31


def test_mass_spread_option_follows_alg_5_2_or_alg_5_3_as_printed() -> None:
    def last_share(mass_spread: str) -> tuple[float, float]:
        a = Automaton(resolve("carla", CARLA_OPTIONS, {"standardize": False, "window": 4,
                                                        "mass_spread": mass_spread}))
        for i in range(9):
            a.update(0.5 + (0.01 if i % 2 else -0.01), 1.0)
        cum = a.mix.cum
        return (cum[-1] - cum[-2]) / cum[-1], a.spread_now()

    current, lam_k = last_share("current")
    initial, _ = last_share("initial")
    assert lam_k < 0.05  # converged actions: the spreading rate has shrunk
    # share = d/(1+d) with d = alpha * lambda * sqrt(2 pi) (Z = 1 for these narrow bells)
    d_cur, d_init = current / (1 - current), initial / (1 - initial)
    assert d_cur == pytest.approx(0.1 * lam_k * math.sqrt(2 * math.pi), rel=1e-9)
    assert d_init == pytest.approx(0.1 * 0.2 * math.sqrt(2 * math.pi), rel=1e-9)


@pytest.mark.parametrize("kind", ["carla-budget", "carla", "escarla", "cala"])
def test_density_integrates_to_one_in_engineering_units(kind: str) -> None:
    opts: dict[str, Any] = {"max_phase_trials": 40} if kind == "escarla" else {}
    learner = make_learner(kind, BOUNDS, seed=0, **opts)
    run(learner, 120)  # ESCARLA is then in a later phase, with a part of each range cut
    assert learner.param_bounds() == BOUNDS
    for name, (lo, hi) in BOUNDS.items():
        x = np.linspace(lo, hi, 40001)
        f = learner.density(name, x)
        assert f is not None and np.all(f >= 0)
        area = float(np.sum(f) * (x[1] - x[0]))
        # CALA clips the mass of draws outside the range onto the bounds
        assert area == pytest.approx(1.0, abs=2e-3) if kind != "cala" else 0.0 < area <= 1.0
    policy = learner.policy()
    assert set(policy) == set(BOUNDS) and all(v["std"] > 0 for v in policy.values())
    with pytest.raises(UsageError, match="unknown parameter 'kd'"):
        learner.density("kd", np.array([1.0]))


def test_hoo_has_no_density() -> None:
    learner = HOO(BOUNDS, seed=0)
    assert learner.density("kp", np.array([1.0])) is None
    assert learner.policy() == {}


_NAMES = st.lists(st.from_regex(r"[a-z][a-z0-9_]{0,6}", fullmatch=True), min_size=1,
                  max_size=4, unique=True)


@pytest.mark.parametrize("kind", sorted(LEARNERS))
@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(names=_NAMES, seed=st.integers(0, 2**16), data=st.data())
def test_state_round_trip_keeps_the_parameter_order(kind: str, names: list[str], seed: int,
                                                    data: st.DataObject) -> None:
    """A state written with sorted keys (as the run directory writes it) comes back with
    each parameter's policy under its own name, whatever the names and their order: the
    same draws, value for value and in the same order, and the same densities."""
    lows = data.draw(st.lists(st.floats(-100, 100), min_size=len(names), max_size=len(names)))
    spans = data.draw(st.lists(st.floats(0.5, 50), min_size=len(names), max_size=len(names)))
    bounds = {n: (lo, lo + w) for n, lo, w in zip(names, lows, spans, strict=True)}
    peak = {n: lo + 0.3 * w for n, lo, w in zip(names, lows, spans, strict=True)}

    def fn(c: dict[str, float]) -> float:
        return -sum(((c[n] - peak[n]) / (bounds[n][1] - bounds[n][0])) ** 2 for n in names)

    original = make_learner(kind, bounds, seed=seed,
                            hints={"baseline": dict(peak), "trials": 40})
    run(original, 25, fn)
    state = json.loads(json.dumps(original.state_dict(), sort_keys=True, allow_nan=False))
    resumed = learner_from_state(state)
    assert [list(c.items()) for c in run(original, 10, fn)] == \
        [list(c.items()) for c in run(resumed, 10, fn)]
    assert list(resumed.recommend().items()) == list(original.recommend().items())
    assert list(resumed.param_bounds()) == names or not original.param_bounds()
    for n, (lo, hi) in bounds.items():
        x = np.linspace(lo, hi, 33)
        a, b = original.density(n, x), resumed.density(n, x)
        assert (a is None and b is None) or (
            a is not None and b is not None and np.array_equal(a, b))
