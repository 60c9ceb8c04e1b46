"""The trust-region search that proposes the default learner's first draws."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from carlatune.learners import learner_from_state, make_learner
from carlatune.learners.base import Learner
from carlatune.learners.budget import BudgetCARLA
from carlatune.learners.localmodel import neighbours_needed
from carlatune.learners.localsearch import POLL_AFTER, RHO_MIN, RHO_START, TrustRegion

BOUNDS = {"a": (0.0, 10.0), "b": (-1.0, 1.0)}


def _reward(c: dict[str, float]) -> float:
    # one smooth maximum at a = 6, b = 0.2, near the baseline below
    return -((c["a"] - 6.0) / 10.0) ** 2 - 2.0 * ((c["b"] - 0.2) / 2.0) ** 2


BASELINE = {"a": 5.0, "b": 0.0}


def _run(learner: Learner, steps: int) -> list[float]:
    out = []
    for _ in range(steps):
        c = learner.ask()
        r = _reward(c)
        learner.tell(c, r)
        out.append(r)
    return out


def test_it_asks_the_start_then_one_probe_a_coordinate() -> None:
    tr = TrustRegion([0.5, 0.9])
    assert tr.propose() == [0.5, 0.9]
    tr.told([0.5, 0.9], 1.0)
    assert tr.propose() == pytest.approx([0.5 + RHO_START, 0.9])
    tr.told(tr.propose(), 0.5)
    # the second probe would leave the box upwards: it goes the other way
    assert tr.propose() == pytest.approx([0.5, 0.9 - RHO_START])


def test_it_steps_up_a_linear_slope_and_moves_its_centre() -> None:
    tr = TrustRegion([0.2, 0.2])
    for _ in range(8):
        x = tr.propose()
        tr.told(x, 3.0 * x[0] + x[1])
    assert tr.centre[0] > 0.6 and tr.rho == RHO_START
    assert tr.best == pytest.approx(3.0 * tr.centre[0] + tr.centre[1])


def _sloped() -> TrustRegion:
    """A search past its probes whose slope points along the first parameter, up."""
    tr = TrustRegion([0.5, 0.5])
    for x, r in (([0.5, 0.5], 0.0), ([0.6, 0.5], 0.3), ([0.5, 0.6], 0.1)):
        tr.points.append((x, r))
    tr.best, tr.started, tr.probes, tr.centre = 0.3, True, 2, [0.6, 0.5]
    return tr


def test_a_step_that_does_not_beat_the_best_halves_the_step() -> None:
    tr = _sloped()
    tr.told(tr.propose(), -1.0)
    assert tr.rho == pytest.approx(RHO_START / 2) and tr.centre == [0.6, 0.5]
    assert tr.poll == [] and tr.fails == 1


def _two_failed_steps() -> TrustRegion:
    tr = _sloped()
    for _ in range(POLL_AFTER):
        tr.told(tr.propose(), -1.0)
    return tr


def test_a_flat_fit_polls_at_once() -> None:
    tr = TrustRegion([0.5, 0.5])
    for _ in range(3):
        tr.told(tr.propose(), 0.0)       # the start and both probes: all level
    x = tr.propose()
    assert tr.poll and tr.rho == RHO_START
    assert sum(abs(a - b) > 1e-12 for a, b in zip(x, [0.5, 0.5], strict=True)) == 1


def test_failed_steps_in_a_row_start_a_poll_of_the_coordinates() -> None:
    tr = _two_failed_steps()
    rho = RHO_START / 2 ** (POLL_AFTER - 1)
    assert tr.rho == pytest.approx(rho) and tr.centre == [0.6, 0.5] and tr.poll
    polled = []
    for _ in range(4):
        x = tr.propose()
        polled.append(x)
        tr.told(x, -1.0)
    # rho either way along each parameter, one parameter's two moves after the other's
    moves = [(i, round((p[i] - c) / rho)) for p in polled
             for i, c in enumerate((0.6, 0.5)) if abs(p[i] - c) > 1e-12]
    assert sorted(moves) == [(0, -1), (0, 1), (1, -1), (1, 1)]
    assert moves[0][0] == moves[1][0]
    # a poll in which no point beats the best halves the step
    assert tr.rho == pytest.approx(rho / 2) and tr.poll == []


def test_the_first_poll_point_that_beats_the_best_ends_the_poll() -> None:
    tr = _two_failed_steps()
    rho = tr.rho
    x = tr.propose()
    tr.told(x, 2.0)
    assert tr.centre == x and tr.best == 2.0 and tr.poll == [] and tr.fails == 0
    assert tr.rho == rho


def test_a_step_the_box_clips_onto_a_measured_trial_is_not_asked_again() -> None:
    """At a bound with the slope pointing out of the box, the step lands on the centre: the
    search polls instead of measuring the centre over and over."""
    tr = TrustRegion([0.0, 0.5])
    asked = []
    for _ in range(12):
        x = tr.propose()
        asked.append(x)
        # rises towards a = 0 (out of the box) and peaks at b = 0.55
        tr.told(x, -x[0] - (x[1] - 0.55) ** 2)
    distinct = {tuple(round(v, 9) for v in x) for x in asked}
    assert len(distinct) == len(asked)
    assert all(0.0 <= v <= 1.0 for x in asked for v in x)
    assert abs(tr.centre[1] - 0.55) < abs(0.5 - 0.55)


@settings(max_examples=60, deadline=None)
@given(start=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=3),
       peak=st.lists(st.floats(-0.5, 1.5), min_size=3, max_size=3),
       curve=st.lists(st.floats(0.1, 10.0), min_size=3, max_size=3))
def test_the_search_stays_in_the_box_never_repeats_and_never_loses_its_best(
        start: list[float], peak: list[float], curve: list[float]) -> None:
    """It asks no trial twice until its step is below RHO_MIN; then it re-measures its best."""
    tr = TrustRegion(start)
    asked: list[tuple[float, ...]] = []
    best = -np.inf
    for _ in range(30):
        x = tr.propose()
        assert all(0.0 <= v <= 1.0 for v in x)
        if tuple(x) in asked:
            assert tr.rho < RHO_MIN and x == tr.centre
        else:
            asked.append(tuple(x))
        r = -sum(c * (v - p) ** 2 for v, p, c in zip(x, peak, curve, strict=False))
        tr.told(x, r)
        best = max(best, r)
        assert tr.best == best


def test_a_failed_trial_is_never_the_best() -> None:
    tr = TrustRegion([0.5])
    tr.told(tr.propose(), 1.0)
    tr.told(tr.propose(), None)
    assert tr.centre == [0.5] and tr.points == [([0.5], 1.0)]


def test_the_learners_first_draws_are_the_search_from_the_baseline() -> None:
    learner = make_learner("carla-budget", BOUNDS, seed=1,
                           hints={"trials": 60, "baseline": BASELINE})
    assert learner.ask() == BASELINE
    k = neighbours_needed(2)
    asked = [BASELINE]
    learner.tell(BASELINE, _reward(BASELINE))
    for _ in range(k - 1):
        c = learner.ask()
        learner.tell(c, _reward(c))
        asked.append(c)
    # each within the first step of the path it took from the baseline
    assert all(abs(c["a"] - 5.0) <= 10.0 * RHO_START * k for c in asked)
    assert max(_reward(c) for c in asked) > _reward(BASELINE)


def test_without_a_baseline_it_draws_what_the_densities_alone_draw() -> None:
    on = make_learner("carla-budget", BOUNDS, seed=3, hints={"trials": 40})
    off = make_learner("carla-budget", BOUNDS, seed=3, hints={"trials": 40},
                       local_start=False)
    assert _run(on, 40) == _run(off, 40)


def test_it_pays_near_a_working_baseline() -> None:
    """The regret of the first 30 trials, median over seeds, on a smooth reward whose
    maximum is near the baseline: the search spends them near it."""
    regret = {}
    for flag in (True, False):
        regret[flag] = float(np.median([
            -sum(_run(make_learner("carla-budget", BOUNDS, seed=s, local_start=flag,
                                   hints={"trials": 60, "baseline": BASELINE}), 30))
            for s in range(8)]))
    assert regret[True] < 0.5 * regret[False]


def test_a_learner_in_its_search_survives_json_draw_for_draw() -> None:
    learner = make_learner("carla-budget", BOUNDS, seed=4,
                           hints={"trials": 80, "baseline": BASELINE})
    _run(learner, 7)
    copy = learner_from_state(json.loads(json.dumps(learner.state_dict(), sort_keys=True)))
    assert _run(copy, 40) == _run(learner, 40)


def test_a_checkpoint_from_before_the_search_carries_on_without_it() -> None:
    learner = make_learner("carla-budget", BOUNDS, seed=5, local_start=False,
                           hints={"trials": 80, "baseline": BASELINE})
    _run(learner, 5)
    state = learner.state_dict()
    del state["options"]["local_start"]
    del state["local"]
    copy = learner_from_state(json.loads(json.dumps(state)))
    assert isinstance(copy, BudgetCARLA) and copy.options["local_start"] is False
    assert _run(copy, 20) == _run(learner, 20)


def _searched(seed: int, **options: object) -> BudgetCARLA:
    """A learner just past its search's part of a run."""
    learner = make_learner("carla-budget", BOUNDS, seed=seed,
                           hints={"trials": 200, "baseline": BASELINE}, **options)
    assert isinstance(learner, BudgetCARLA)
    _run(learner, neighbours_needed(2))
    return learner


def test_after_its_search_the_warm_bell_is_at_the_searchs_best() -> None:
    learner = _searched(6)
    assert learner.local is not None and learner.handed
    best = max(learner.seen, key=lambda t: t[1])[0]
    # the baseline is at 0.5, 0.5 in unit coordinates; the search moved from it
    assert learner.local.centre == best and max(abs(v - 0.5) for v in best) > 0.05
    for i, at in enumerate(best):
        warm = learner.warm[i]
        assert abs(learner.centres[int(np.argmax(warm))] - at) <= 1.0 / len(warm)
        assert warm.sum() / learner.dens[i].sum() == pytest.approx(
            learner.options["warm_mass"])


def test_after_its_search_the_densities_draw_its_best_together() -> None:
    learner = _searched(7, model_share=0.0)
    assert learner.local is not None
    at = np.asarray(learner.local.centre)
    near = 0
    draws = 2000
    for _ in range(draws):
        learner.ask()
        assert learner.pending_unit is not None
        if np.max(np.abs(np.asarray(learner.pending_unit) - at)) < 3 * 0.05:
            near += 1
        learner.pending = learner.pending_unit = None
    # the warm bell's share, drawn with both parameters near the search's best (drawn each
    # alone, as many pairs would land there as the product of the marginals' shares)
    assert near / draws >= 0.9 * learner.options["warm_mass"]


def test_without_a_warm_start_nothing_is_handed_over() -> None:
    learner = _searched(8, warm_start=False)
    assert learner.handed and all(not w.any() for w in learner.warm)


def test_a_checkpoint_from_before_the_hand_over_carries_on_without_it() -> None:
    learner = make_learner("carla-budget", BOUNDS, seed=9,
                           hints={"trials": 200, "baseline": BASELINE})
    _run(learner, 5)
    state = learner.state_dict()
    del state["handed"]
    old = learner_from_state(json.loads(json.dumps(state)))
    new = learner_from_state(json.loads(json.dumps(learner.state_dict())))
    assert isinstance(old, BudgetCARLA) and isinstance(learner, BudgetCARLA)
    assert old.handed and not learner.handed
    # as the learner would go on with the hand-over switched off, draw for draw
    learner.handed = True
    steps = neighbours_needed(2) + 20
    assert _run(old, steps) == _run(learner, steps) != _run(new, steps)
