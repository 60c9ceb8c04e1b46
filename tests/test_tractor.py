"""The tractor's eight (thesis 6.2.2): its geometry, where a trial begins, and why eq 6.15
can tell the true slip factor from its neighbours there."""

from __future__ import annotations

import json
import math
import statistics
from collections.abc import Mapping

import pytest
from carlatune.drivers.sim.tractor import EightPath, Tractor

from carlatune.bench import machines
from carlatune.derived import tractor_gains_from_slip
from carlatune.errors import UsageError
from carlatune.profile import load_profile


def run_gains(plant: Tractor, params: Mapping[str, float]) -> list[dict[str, float]]:
    """One trial with ``params`` written: the start edge, every output until done (which
    the plant must reach within its trial time)."""
    plant.step({**params, "start": 0.0})
    running = {**params, "start": 1.0}
    trace = [plant.step(running)]
    while trace[-1]["done"] < 1.0:
        assert len(trace) * plant.dt < plant.trial_time + 5.0
        trace.append(plant.step(running))
    return trace


def run_turn(plant: Tractor, slip: float) -> list[dict[str, float]]:
    """One trial with the eq 6.14 gains of ``slip``."""
    return run_gains(plant, {**tractor_gains_from_slip(slip), "slip": slip})


@pytest.mark.parametrize("straight", [0.0, 20.0, 60.0])
def test_the_eight_is_one_smooth_path_through_the_origin(straight: float) -> None:
    path = EightPath(15.0, straight)
    arc = path.radius * path.sweep
    joints = [(path.point(0, 0.0), None), (path.point(0, straight), path.point(1, 0.0)),
              (path.point(1, arc), path.point(2, 0.0)), (path.point(2, straight), None)]
    for a, b in joints[1:3]:
        assert b is not None
        assert a == pytest.approx(b, abs=1e-9)  # position and heading join
    start, end = joints[0][0], joints[3][0]
    assert start[:2] == pytest.approx((0.0, 0.0), abs=1e-9)
    assert end[:2] == pytest.approx((0.0, 0.0), abs=1e-9)
    # the next turn (the mirror image, y -> -y) leaves the origin the way this one came in
    assert start[2] == pytest.approx(-end[2], abs=1e-9)
    assert path.length == pytest.approx(2 * straight + arc)
    # the straights are tangent to the loop: the joint lies on the circle, square to its radius
    x, y, heading = path.point(0, straight)
    radial = (x, y - path.centre)
    assert math.hypot(*radial) == pytest.approx(path.radius)
    assert radial[0] * math.cos(heading) + radial[1] * math.sin(heading) == pytest.approx(
        0.0, abs=1e-9)


def test_without_straights_the_eight_is_two_circles_touching_at_the_origin() -> None:
    path = EightPath(15.0, 0.0)
    assert path.centre == pytest.approx(15.0) and path.sweep == pytest.approx(2 * math.pi)
    plant = Tractor(straight=0.0)
    plant.reset(seed=0)
    trace = run_turn(plant, 0.6)
    assert len(trace) * plant.dt == pytest.approx(2 * math.pi * 15.0 / plant.speed, rel=0.05)
    assert all(o["curvature"] != 0.0 for o in trace)


def test_feed_forward_only_where_the_reference_turns() -> None:
    plant = Tractor(gps_noise=0.0, heading_noise=0.0)
    plant.reset(seed=0)
    trace = run_turn(plant, 0.6)
    curvatures = [o["curvature"] for o in trace]
    assert curvatures[0] == 0.0 and curvatures[-1] == 0.0  # a trial starts and ends straight
    assert {abs(c) for c in curvatures} == {0.0, 1.0 / plant.radius}
    on_loop = sum(c != 0.0 for c in curvatures) / len(curvatures)
    path = plant.path
    assert on_loop == pytest.approx(path.radius * path.sweep / path.length, abs=0.02)
    # on a straight with no error the wheels point straight ahead
    assert abs(trace[0]["steer_command"]) < 0.5


def test_a_trial_begins_where_the_previous_turns_error_has_died_away() -> None:
    """Why eq 6.15 works on this eight: y_k0 is read on the straight, after the loop's
    transient, where the error hardly moves for a second, so neither the previous turn's
    error nor the start edge's timing sets it. On two circles touching at the origin it is
    read inside the transient of the curvature flip."""
    first_second: dict[float, list[float]] = {}
    for straight in (60.0, 0.0):
        plant = Tractor(straight=straight, gps_noise=0.0, heading_noise=0.0)
        plant.reset(seed=0)
        run_turn(plant, 0.6)
        bad = run_turn(plant, 0.45)  # a poor slip, far off the path in its loop
        nxt = run_turn(plant, 0.6)
        first_second[straight] = [o["error"] for o in nxt[:5]]
        if straight:
            assert abs(nxt[0]["error"]) < 0.05 * max(abs(o["error"]) for o in bad)
    swing = {k: max(v) - min(v) for k, v in first_second.items()}
    assert swing[60.0] < 0.002 < 0.02 < swing[0.0]


def test_eq_6_15_ranks_the_true_slip_above_its_neighbours() -> None:
    rewards: dict[float, float] = {}
    areas: dict[float, float] = {}
    for slip in (0.5, 0.6, 0.7):
        plant = Tractor()
        plant.reset(seed=3)
        turns = [run_turn(plant, slip) for _ in range(6)]
        rewards[slip] = statistics.median(-t[-1]["cost"] for t in turns[2:])
        areas[slip] = statistics.median(t[-1]["area"] for t in turns[2:])
    assert rewards[0.6] > rewards[0.5] and rewards[0.6] > rewards[0.7]
    assert areas[0.6] < areas[0.5] and areas[0.6] < areas[0.7]


def test_recovery_puts_the_tractor_back_on_the_segment_it_left() -> None:
    plant = Tractor(max_error=1.0)
    plant.reset(seed=0)
    trace = run_turn(plant, 0.1)  # a slip far too small: the loop is driven much too wide
    assert trace[-1]["recoveries"] >= 1
    assert max(abs(o["error"]) for o in trace) <= 1.0


def test_a_turn_that_never_ends_is_lost_and_the_next_gains_take_over() -> None:
    """Weak damping and a strong integral can leave the tractor circling within max_error
    of its loop: never recovered, never back at the origin where new gains begin. The
    operator then drives it to the origin: that trial counts as a lost turn, and the next
    one runs with its own gains instead of reporting the circling turn's cost again."""
    plant = Tractor()
    plant.reset(seed=0)
    good = {**tractor_gains_from_slip(0.5), "slip": 0.5}
    bad = {"kp": 0.294, "kd": 0.563, "ki": 0.454, "slip": 0.5}

    first = run_gains(plant, good)
    lost = run_gains(plant, bad)
    assert lost[-1]["cost"] == plant.max_error
    assert lost[-1]["area"] >= plant.max_error * plant.path.length
    assert lost[-1]["recoveries"] > first[-1]["recoveries"]
    after = run_gains(plant, good)
    assert abs(after[-1]["cost"] - first[-1]["cost"]) < 0.05
    assert len(after) == pytest.approx(len(first), abs=3)


def test_straight_must_not_be_negative() -> None:
    with pytest.raises(UsageError, match="straight"):
        Tractor(straight=-1.0)


# -- the benchmark's best fixed slip ---------------------------------------------------------------
def test_best_fixed_slip_refines_the_coarse_grid(monkeypatch: pytest.MonkeyPatch) -> None:
    tried: list[float] = []

    def area(profile: object, seed: int, candidate: Mapping[str, float]) -> float:
        tried.append(candidate["slip"])
        return 1.0 + (candidate["slip"] - 0.647) ** 2

    monkeypatch.setattr(machines, "_held_area", area)
    best, areas = machines.best_fixed_slip(load_profile("tractor"), 0)
    assert best == pytest.approx(0.64)  # between the coarse grid's 0.6 and 0.7
    assert set(machines.COARSE_SLIPS) <= set(areas)
    fine = sorted(s for s in areas if s not in machines.COARSE_SLIPS)
    assert fine[0] == pytest.approx(0.52) and fine[-1] == pytest.approx(0.68)
    assert len(tried) == len(set(tried))  # no slip driven twice


def test_initial_error_is_the_y_k0_of_eq_6_15() -> None:
    plant = Tractor(gps_noise=0.0, heading_noise=0.0)
    plant.reset(seed=0)
    run_turn(plant, 0.45)
    out = run_turn(plant, 0.6)
    # eq 6.15's cost is mean |y| over the turn minus |y_k0|
    y0 = plant.initial_error
    assert y0 >= 0.0
    assert y0 == pytest.approx(abs(out[0]["error"]), abs=0.01)
    assert out[-1]["cost"] > -y0


def test_tractor_reward_command_measures_the_groups() -> None:
    from click.testing import CliRunner

    from carlatune.bench.tractor_reward import main

    r = CliRunner().invoke(main, ["--turns", "40", "--json", "--plant-options",
                                  '{"gps_noise": 0.0}'])
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)
    assert res["settings"]["plant_options"] == {"gps_noise": 0.0}
    assert sum(g["turns"] for g in res["groups"].values()) <= 40
    assert res["groups"]["0.6"]["turns"] > 0 and res["std of |y_k0| (mm)"] >= 0.0
    bad = CliRunner().invoke(main, ["--turns", "4", "--plant-options", '{"gps_noize": 0}'])
    assert bad.exit_code == 2 and "gps_noize" in bad.output
