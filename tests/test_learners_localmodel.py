"""The local quadratic model of the default learner's model draws, and the draws."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from carlatune.learners import budget as budget_module
from carlatune.learners import learner_from_state, make_learner
from carlatune.learners.base import Learner
from carlatune.learners.budget import BudgetCARLA
from carlatune.learners.localmodel import MIN_FIT, neighbours_needed, quadratic_step


def _quadratic(x: np.ndarray) -> np.ndarray:
    # maximum 1 at (0.6, 0.3), the axes of different curvature and correlated
    d = x - np.array([0.6, 0.3])
    return 1.0 - (4.0 * d[:, 0] ** 2 + 2.0 * d[:, 0] * d[:, 1] + 3.0 * d[:, 1] ** 2)


def _points(n: int, centre: tuple[float, float], width: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(np.asarray(centre) + width * rng.standard_normal((n, 2)), 0.0, 1.0)


def test_an_exact_quadratic_steps_to_its_maximum() -> None:
    xs = _points(30, (0.5, 0.4), 0.2)
    step = quadratic_step(xs.tolist(), _quadratic(xs).tolist(), [0.5, 0.4], radius=1.0)
    assert step is not None
    assert step == pytest.approx([0.1, -0.1], abs=1e-9)


def test_the_step_is_no_longer_than_the_radius_nor_the_neighbours_reach() -> None:
    xs = _points(30, (0.2, 0.8), 0.02)
    rs = _quadratic(xs).tolist()
    short = quadratic_step(xs.tolist(), rs, [0.2, 0.8], radius=0.01)
    assert short is not None and np.linalg.norm(short) == pytest.approx(0.01)
    far = quadratic_step(xs.tolist(), rs, [0.2, 0.8], radius=10.0)
    reach = max(np.linalg.norm(xs - [0.2, 0.8], axis=1))
    assert far is not None and np.linalg.norm(far) <= reach + 1e-12
    # towards the maximum all the same
    assert float(np.dot(far, [0.4, -0.5])) > 0


def test_a_fit_without_a_maximum_steps_up_its_gradient() -> None:
    xs = _points(30, (0.5, 0.5), 0.1)
    rs = (xs[:, 0] ** 2 + 0.5 * xs[:, 1]).tolist()   # convex: no maximum
    step = quadratic_step(xs.tolist(), rs, [0.5, 0.5], radius=0.05)
    assert step is not None
    assert np.linalg.norm(step) == pytest.approx(0.05)
    assert step[0] > 0 and step[1] > 0


@given(scale=st.floats(1e-4, 1e4), shift=st.floats(-1e4, 1e4),
       convex=st.booleans(), seed=st.integers(0, 2**16))
@settings(max_examples=60, deadline=None)
def test_the_step_does_not_depend_on_the_rewards_units(scale: float, shift: float,
                                                       convex: bool, seed: int) -> None:
    # the same trials, their rewards scaled and shifted: the same step, in both branches
    # (with a maximum, and without one, where the step follows the gradient's direction)
    xs = _points(neighbours_needed(2), (0.5, 0.5), 0.1, seed=seed)   # all of them neighbours
    rs = xs[:, 0] ** 2 + 0.5 * xs[:, 1] if convex else _quadratic(xs)
    base = quadratic_step(xs.tolist(), rs.tolist(), [0.5, 0.5], radius=0.3)
    moved = quadratic_step(xs.tolist(), (scale * rs + shift).tolist(), [0.5, 0.5],
                           radius=0.3)
    assert base is not None and moved is not None
    assert moved == pytest.approx(base, abs=1e-6)
    if convex:
        assert np.linalg.norm(base) == pytest.approx(
            min(0.3, max(np.linalg.norm(xs - 0.5, axis=1))))


def test_too_few_trials_flat_rewards_and_noise_propose_nothing() -> None:
    k = neighbours_needed(2)
    xs = _points(k, (0.5, 0.5), 0.1)
    assert quadratic_step(xs[:-1].tolist(), _quadratic(xs[:-1]).tolist(), [0.5, 0.5],
                          1.0) is None
    assert quadratic_step(xs.tolist(), [0.3] * k, [0.5, 0.5], 1.0) is None
    noise = np.random.default_rng(1).standard_normal(k)
    assert quadratic_step(xs.tolist(), noise.tolist(), [0.5, 0.5], 1.0) is None
    assert MIN_FIT == 0.5


def test_one_catastrophic_trial_among_the_neighbours_proposes_nothing() -> None:
    xs = _points(30, (0.5, 0.4), 0.2)
    rs = _quadratic(xs)
    assert quadratic_step(xs.tolist(), rs.tolist(), [0.5, 0.4], 1.0) is not None
    rs[int(np.argmin(np.linalg.norm(xs - [0.5, 0.4], axis=1)))] = -1000.0
    assert quadratic_step(xs.tolist(), rs.tolist(), [0.5, 0.4], 1.0) is None


def _run(learner: Learner, steps: int) -> list[float]:
    regrets = []
    for _ in range(steps):
        c = learner.ask()
        x = np.array([[c["a"], c["b"]]])
        r = float(_quadratic(x)[0])
        learner.tell(c, r)
        regrets.append(1.0 - r)
    return regrets


BOUNDS = {"a": (0.0, 1.0), "b": (0.0, 1.0)}


def test_model_draws_pay_on_a_smooth_reward() -> None:
    """On a noise-free quadratic the model's draws take the later trials closer to the
    maximum than the densities alone do (the median over seeds of the last 20 of 60)."""
    late = {}
    for share in (0.0, 0.7):
        late[share] = float(np.median([
            np.mean(_run(make_learner("carla-budget", BOUNDS, seed=s, hints={"trials": 60},
                                      model_share=share), 60)[-20:])
            for s in range(10)]))
    assert late[0.7] < 0.5 * late[0.0]


def test_no_model_share_never_fits(monkeypatch: pytest.MonkeyPatch) -> None:
    learner = make_learner("carla-budget", BOUNDS, seed=2, hints={"trials": 40},
                           model_share=0.0)
    called: list[int] = []
    monkeypatch.setattr(budget_module, "quadratic_step", lambda *a, **k: called.append(1))
    _run(learner, 40)
    assert called == []


def test_a_learner_with_model_draws_survives_json_draw_for_draw() -> None:
    learner = make_learner("carla-budget", BOUNDS, seed=4, hints={"trials": 80})
    _run(learner, 40)
    copy = learner_from_state(json.loads(json.dumps(learner.state_dict(), sort_keys=True)))
    assert [copy.ask() for _ in range(1)] == [learner.ask() for _ in range(1)]
    a, b = _run(learner, 30), _run(copy, 30)
    assert a == b


def test_a_checkpoint_from_before_model_draws_carries_on_without_them() -> None:
    learner = make_learner("carla-budget", BOUNDS, seed=5, hints={"trials": 80},
                           model_share=0.0)
    _run(learner, 30)
    state = learner.state_dict()
    del state["options"]["model_share"]
    copy = learner_from_state(json.loads(json.dumps(state)))
    assert isinstance(copy, BudgetCARLA) and copy.options["model_share"] == 0.0
    assert _run(copy, 20) == _run(learner, 20)
