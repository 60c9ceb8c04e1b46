"""Physics of each simulated machine: behaviour a wrong model would fail."""

from __future__ import annotations

import itertools
import math
import statistics
from collections.abc import Mapping
from typing import Any

import numpy as np
import pytest
from carlatune.drivers.sim.dc_motor import DCMotor
from carlatune.drivers.sim.double_integrator import DoubleIntegrator
from carlatune.drivers.sim.fopdt_pid import FopdtPid
from carlatune.drivers.sim.linear_motor import LinearMotor
from carlatune.drivers.sim.plant import Plant
from carlatune.drivers.sim.reservoirs import Reservoirs, transfer_price
from carlatune.drivers.sim.tractor import Tractor
from carlatune.drivers.sim.wire_winder import WireWinder
from hypothesis import given, settings
from hypothesis import strategies as st

from carlatune.bench.references import (
    best_linear_gains,
    fopdt_simc_gains,
    fopdt_ziegler_nichols_gains,
    linear_motor_optimal_stroke,
    lqr_reference,
    reservoir_cost_map,
    tractor_reference,
    wire_winder_optimum,
)
from carlatune.derived import tractor_gains_from_slip
from carlatune.errors import UsageError


def run_trial(plant: Plant, params: Mapping[str, float]) -> list[dict[str, float]]:
    """One trial: a rising edge of start with ``params``, every output until done."""
    plant.step({**params, "start": 0.0})
    running = {**params, "start": 1.0}
    trace = [plant.step(running)]
    limit = math.ceil(plant.trial_time / plant.dt) + 5
    while trace[-1]["done"] < 1.0:
        assert len(trace) < limit, "trial did not end within trial_time"
        trace.append(plant.step(running))
    return trace


# -- linear motor -------------------------------------------------------------------------------
def test_optimal_stroke_fires_the_sensor_at_t0() -> None:
    plant = LinearMotor(friction_noise=0.0)
    plant.reset(seed=4)
    stroke = linear_motor_optimal_stroke(plant, "time", target_time=0.3)
    last = run_trial(plant, {"stroke": stroke})[-1]
    assert last["first_fire_time"] == pytest.approx(0.3, abs=0.002)
    reward = math.exp(-1000 * (last["first_fire_time"] - 0.3) ** 2)
    assert reward > 0.99


def test_time_task_reward_falls_off_either_side_of_the_optimum() -> None:
    plant = LinearMotor(friction_noise=0.0)
    plant.reset(seed=4)
    best = linear_motor_optimal_stroke(plant, "time", target_time=0.3)

    def reward(stroke: float) -> float:
        t = run_trial(plant, {"stroke": stroke})[-1]["first_fire_time"]
        return math.exp(-1000 * (t - 0.3) ** 2)

    assert reward(best) > reward(best - 0.05) > reward(best - 0.15)
    assert reward(best) > reward(best + 0.05) > reward(best + 0.3)


def test_a_short_stroke_never_reaches_the_sensor() -> None:
    plant = LinearMotor()
    plant.reset(seed=0)
    last = run_trial(plant, {"stroke": 0.1})[-1]
    assert last["first_fire_time"] == plant.window
    assert last["fire_fraction"] == 0.0


def test_position_optimum_stops_the_element_in_front_of_the_sensor() -> None:
    plant = LinearMotor(friction_noise=0.0)
    plant.reset(seed=2)
    stroke = linear_motor_optimal_stroke(plant, "position")
    assert 0.3 < stroke < 0.5  # the thesis puts it "around 0.4"
    trace = run_trial(plant, {"stroke": stroke})
    assert trace[-1]["fire_fraction"] > 0.85
    assert trace[-1]["position"] == pytest.approx(plant.sensor_position + 0.005, abs=0.001)
    # passing by quickly fires only briefly: a needle in a haystack
    assert run_trial(plant, {"stroke": stroke + 0.05})[-1]["fire_fraction"] < 0.01


def test_friction_is_stochastic_and_drifts_by_day() -> None:
    plant = LinearMotor(trials_per_day=5)
    plant.reset(seed=1)
    times, days = [], []
    for _ in range(15):
        times.append(run_trial(plant, {"stroke": 0.6})[-1]["first_fire_time"])
        days.append(plant.day_friction())
    assert len(set(times)) == 15  # the same stroke never gives quite the same result
    assert days[0] == days[4] != days[5] == days[9] != days[10]
    # one day per seed when trials_per_day is 0
    one_day = LinearMotor()
    frictions = set()
    for seed in range(5):
        one_day.reset(seed=seed)
        frictions.add(one_day.day_friction())
    assert len(frictions) == 5


def test_mass_returns_home_at_start() -> None:
    plant = LinearMotor()
    plant.reset(seed=0)
    run_trial(plant, {"stroke": 0.8})
    plant.step({"stroke": 0.8, "start": 0.0})
    first = plant.step({"stroke": 0.8, "start": 1.0})
    assert first["position"] < 0.05 and first["motor"] == 1.0


def test_optimal_stroke_rejects_an_unknown_task() -> None:
    with pytest.raises(UsageError, match="task"):
        linear_motor_optimal_stroke(LinearMotor(), "speed")


# -- tractor ------------------------------------------------------------------------------------
def test_gain_formula_is_eq_6_14_and_places_a_triple_pole() -> None:
    kt, kd_eq, v, lt = 0.6, 5.0, 2.0, 2.5
    g = tractor_gains_from_slip(kt, kd_eq=kd_eq, speed=v, wheelbase=lt)
    assert g["kd"] == pytest.approx(kd_eq / v**2)
    assert g["kp"] == pytest.approx(kt * v**2 * g["kd"] ** 2 / (3 * lt))
    assert g["ki"] == pytest.approx(kt**2 * v**4 * g["kd"] ** 3 / (27 * lt**2))
    a = kt * v**2 / lt
    poles = np.roots([1.0, a * g["kd"], a * g["kp"], a * g["ki"]])
    assert np.allclose(poles, -kt * kd_eq / (3 * lt), atol=1e-3)


def test_gain_formula_refuses_a_non_positive_slip() -> None:
    with pytest.raises(UsageError, match="slip"):
        tractor_gains_from_slip(0.0)


def _turn_areas(slip: float, turns: int = 5) -> list[float]:
    plant = Tractor()
    plant.reset(seed=5)
    params = {**tractor_gains_from_slip(slip), "slip": slip}
    return [run_trial(plant, params)[-1]["area"] for _ in range(turns)]


def test_true_slip_tracks_better_than_wrong_ones() -> None:
    best = statistics.median(_turn_areas(0.6)[1:])
    assert best < statistics.median(_turn_areas(0.3)[1:])
    assert best < statistics.median(_turn_areas(1.0)[1:])
    assert tractor_reference(Tractor())["slip"] == 0.6


def test_one_trial_is_one_turn_and_steering_stays_within_35_degrees() -> None:
    plant = Tractor()
    plant.reset(seed=0)
    params = {**tractor_gains_from_slip(0.6), "slip": 0.6}
    trace = run_trial(plant, params)
    duration = len(trace) * plant.dt
    # one turn of the eight: a straight, the loop between the straights' tangent points, a
    # straight back to the origin
    r, straight = plant.radius, plant.straight
    loop = r * (2 * math.pi - 2 * math.atan2(straight, r))
    assert duration == pytest.approx((2 * straight + loop) / plant.speed, rel=0.05)
    assert max(abs(o["steer"]) for o in trace) <= 35.0
    # a badly wrong slip factor saturates the steering, still within its limit
    wild = run_trial(plant, {**tractor_gains_from_slip(0.1), "slip": 0.1})
    assert max(abs(o["steer_command"]) for o in wild) == pytest.approx(35.0)
    assert max(abs(o["steer"]) for o in wild) <= 35.0
    # each turn goes round the other circle of the eight
    assert wild[5]["turn"] == -trace[5]["turn"]


def test_cost_is_minus_eq_6_15() -> None:
    plant = Tractor(gps_noise=0.0, heading_noise=0.0)
    plant.reset(seed=0)
    params = {**tractor_gains_from_slip(0.4), "slip": 0.4}
    run_trial(plant, params)
    y0 = abs(plant.step({**params, "start": 0.0})["error"])
    running = {**params, "start": 1.0}
    trace = [plant.step(running)]
    while trace[-1]["done"] < 1.0:
        trace.append(plant.step(running))
    errors = [y0] + [abs(o["error"]) for o in trace]
    mean_abs = sum(0.5 * (a + b) for a, b in itertools.pairwise(errors)) / len(trace)
    assert trace[-1]["cost"] == pytest.approx(mean_abs - y0, abs=1e-9)


# -- double integrator and DC motor ---------------------------------------------------------------
def test_double_integrator_lqr_gains_are_the_thesis_ones() -> None:
    ref = lqr_reference(DoubleIntegrator())
    assert ref.continuous == pytest.approx((math.sqrt(2), 1.0))


def test_dc_motor_lqr_angle_gain_is_the_thesis_one() -> None:
    ref = lqr_reference(DCMotor())
    assert ref.continuous[0] == pytest.approx(22.3607, abs=1e-3)


@pytest.mark.parametrize("plant", [DoubleIntegrator(), DCMotor()], ids=lambda p: p.name)
def test_lqr_gains_beat_detuned_ones(plant: DoubleIntegrator | DCMotor) -> None:
    ref = lqr_reference(plant)
    k1, k2 = ref.best
    for f1, f2 in [(0.5, 1.0), (1.0, 0.5), (2.0, 1.0), (1.0, 2.0), (0.5, 0.5)]:
        assert plant.episode_cost(k1 * f1, k2 * f2) > ref.best_cost
    _gains, cost = best_linear_gains(plant)
    assert cost <= ref.best_cost + 1e-9
    assert cost > 0.95 * ref.best_cost  # the LQR is within 5 % of the best linear policy


@pytest.mark.parametrize("plant", [DoubleIntegrator(), DCMotor()], ids=lambda p: p.name)
def test_a_trial_is_one_episode_scored_by_eq_7_2(plant: DoubleIntegrator | DCMotor) -> None:
    plant.reset(seed=0)
    k1, k2 = lqr_reference(plant).best
    trace = run_trial(plant, {"k1": k1, "k2": k2})
    assert trace[-1]["cost"] == pytest.approx(plant.episode_cost(k1, k2))
    assert trace[-1]["steps"] == len(trace) <= plant.horizon
    # the next episode restarts from the thesis's initial state
    again = run_trial(plant, {"k1": k1, "k2": k2})
    assert again[-1]["cost"] == pytest.approx(trace[-1]["cost"])


def test_leaving_the_bounds_costs_50_and_ends_the_episode() -> None:
    plant = DoubleIntegrator()
    plant.reset(seed=0)
    # pure position feedback with no damping overshoots past p = -1
    trace = run_trial(plant, {"k1": 0.0, "k2": 5.0})
    assert len(trace) < plant.horizon
    assert trace[-1]["cost"] > 50.0
    assert trace[-1]["cost"] == pytest.approx(plant.episode_cost(0.0, 5.0))


def test_dc_motor_saturates_voltage_and_reaches_the_goal() -> None:
    plant = DCMotor()
    plant.reset(seed=0)
    trace = run_trial(plant, {"k1": 22.36, "k2": 1.12})
    assert max(abs(o["voltage"]) for o in trace) == pytest.approx(10.0)
    assert trace[-1]["angle"] == pytest.approx(math.pi, abs=0.01)


# -- FOPDT loop ---------------------------------------------------------------------------------
def test_simc_pid_settles_the_step_without_much_overshoot() -> None:
    plant = FopdtPid()
    plant.reset(seed=0)
    trace = run_trial(plant, {**fopdt_simc_gains(plant), "setpoint": 50.0})
    half = round(plant.half_period / plant.dt)
    up = trace[:half]
    assert up[-1]["pv"] == pytest.approx(60.0, abs=0.2)
    assert trace[-1]["pv"] == pytest.approx(50.0, abs=0.2)
    assert trace[-1]["overshoot"] < 0.1
    # dead time: nothing moves for the first 2 s
    assert up[int(1.5 / plant.dt)]["pv"] == pytest.approx(50.0, abs=1e-9)


def test_detuned_pid_has_a_larger_iae_than_simc() -> None:
    plant = FopdtPid()
    plant.reset(seed=0)
    simc = run_trial(plant, {**fopdt_simc_gains(plant), "setpoint": 50.0})[-1]["iae"]
    slow = run_trial(plant, {"kp": 0.5, "ki": 0.02, "kd": 0.0, "setpoint": 50.0})[-1]["iae"]
    zn = run_trial(plant, {**fopdt_ziegler_nichols_gains(plant), "setpoint": 50.0})[-1]
    assert simc < slow
    assert zn["overshoot"] > 0.2  # Ziegler-Nichols is known to be aggressive


def test_anti_windup_keeps_the_return_step_clean() -> None:
    # the output cannot reach the raised set-point: the integral must not wind up meanwhile
    plant = FopdtPid(u_max=55.0)
    plant.reset(seed=0)
    trace = run_trial(plant, {"kp": 2.5, "ki": 0.25, "kd": 0.0, "setpoint": 50.0})
    half = round(plant.half_period / plant.dt)
    assert max(o["u"] for o in trace) == pytest.approx(55.0)
    back = trace[half:]
    assert max(o["pv"] for o in back) < 55.0 + 0.5
    # after the step down, the loop is back at the operating point within 20 s
    assert back[200]["pv"] == pytest.approx(50.0, abs=0.5)


def test_derivative_acts_on_the_measurement_not_the_setpoint() -> None:
    plant = FopdtPid()
    plant.reset(seed=0)
    first = run_trial(plant, {"kp": 1.0, "ki": 0.0, "kd": 40.0, "setpoint": 50.0})[0]
    # a derivative on the error would kick the output to its limit at the step
    assert first["u"] < 100.0 - 1.0


# -- wire winder --------------------------------------------------------------------------------
def _wind(plant: WireWinder, turns: tuple[float, float], trials: int) -> list[dict[str, float]]:
    return [run_trial(plant, {"left_turn": turns[0], "right_turn": turns[1]})[-1]
            for _ in range(trials)]


def test_optimal_turns_wind_flat_on_flat_flanges() -> None:
    plant = WireWinder()
    plant.reset(seed=0)
    opt = wire_winder_optimum(plant)
    last = _wind(plant, (opt["left_turn"], opt["right_turn"]), 120)
    edges = [abs(o[f"edge_{side}"]) for o in last for side in ("left", "right")]
    # the acceptance band is half a wire diameter; only the tension noise moves the edges
    assert max(edges) < plant.wire
    assert sum(e < 0.5 * plant.wire for e in edges) >= 0.95 * len(edges)


def test_turning_beyond_the_flange_makes_a_hill_that_the_sensor_sees() -> None:
    plant = WireWinder()
    plant.reset(seed=0)
    last = _wind(plant, (51.0, 51.0), 30)[-1]
    assert last["edge_left"] > plant.wire and last["dp_left"] > plant.wire


def test_turning_early_makes_a_valley_the_sensor_hardly_sees() -> None:
    plant = WireWinder()
    plant.reset(seed=0)
    last = _wind(plant, (46.0, 46.0), 30)[-1]
    assert last["edge_left"] < -3 * plant.wire
    assert abs(last["dp_left"]) < abs(last["edge_left"]) / 4


def _impulse_response(plant: WireWinder, error: float, trials: int) -> list[float]:
    """The left edge after one double stroke ``error`` mm long, then at the optimum."""
    plant.reset(seed=0)
    opt = wire_winder_optimum(plant)
    turns = (opt["left_turn"], opt["right_turn"])
    base = _wind(plant, turns, 20)[-1]["edge_left"]
    _wind(plant, (turns[0] + error, turns[1] + error), 1)
    return [o["edge_left"] - base for o in _wind(plant, turns, trials)]


def test_an_edge_defect_heals_over_a_few_layers() -> None:
    quiet = {"sensor_noise": 0.0, "tension_noise": 0.0}
    healed = _impulse_response(WireWinder(**quiet), 0.5, 6)
    # one double stroke 0.5 mm long leaves a hill that each double stroke shrinks by carry^2
    assert healed[0] > 0.1
    ratios = [b / a for a, b in itertools.pairwise(healed)]
    assert ratios == pytest.approx([0.8 ** 2] * len(ratios), abs=0.03)
    # a winding that never heals (carry 1) keeps the hill for good
    kept = _impulse_response(WireWinder(carry=1.0, **quiet), 0.5, 6)
    assert min(kept) > 0.1 and kept[-1] >= kept[0]


def test_a_constant_turning_error_settles_to_a_proportional_defect() -> None:
    plant = WireWinder(sensor_noise=0.0, tension_noise=0.0)
    opt = wire_winder_optimum(plant)["left_turn"]
    defects = {}
    for error in (-0.3, 0.3):
        plant.reset(seed=0)
        defects[error] = _wind(plant, (opt + error, opt + error), 40)[-1]["edge_left"]
    assert defects[0.3] == pytest.approx(-defects[-0.3], rel=0.05)
    assert 0.1 < defects[0.3] < 0.3


def test_round_flanges_bend_and_move_the_optimum() -> None:
    plant = WireWinder(flange="round")
    plant.reset(seed=0)
    start = wire_winder_optimum(plant, 0)["left_turn"]
    assert wire_winder_optimum(plant, 300)["left_turn"] > start + 1.0
    # a turning point that was right at the start leaves a valley as the flange bends out,
    # and turns too short to see it
    last = _wind(plant, (start, start), 150)[-1]
    assert last["left_flange"] > plant.half_width + 1.0
    assert last["edge_left"] < -2 * plant.wire
    assert abs(last["dp_left"]) < abs(last["edge_left"]) / 4


def test_a_flange_bending_several_bins_in_one_layer_uncovers_them_at_the_wires_level(
        ) -> None:
    # 2 mm per layer over 0.25 mm bins: eight bins on the left at once (the right bends 0.7
    # as much), all level with the wire
    plant = WireWinder(flange="round", bend=20.0, layers_per_bobbin=10)
    plant.reset(seed=0)
    left, right = plant.flanges(0.0)
    inside = (plant._x >= -left) & (plant._x <= right)
    plant._h = np.where(inside, 3.0, 0.0)
    plant._layer = 1.0
    plant._move_flanges(inside)
    left, right = plant._flange
    now = (plant._x >= -left) & (plant._x <= right)
    assert (now & ~inside).sum() >= 8 + 5
    assert np.all(plant._h[now] == 3.0)


def test_following_the_drifting_optimum_winds_flat_on_round_flanges() -> None:
    # the strip a bending flange uncovers lies on the flange's slope: no pit at the flange
    plant = WireWinder(flange="round")
    plant.reset(seed=0)
    worst, layer = 0.0, 0.0
    for _ in range(300):
        opt = wire_winder_optimum(plant, layer)
        last = _wind(plant, (opt["left_turn"], opt["right_turn"]), 1)[-1]
        worst = max(worst, abs(last["edge_left"]), abs(last["edge_right"]))
        layer = last["layer"]
    assert worst < plant.wire


def test_the_sensor_sees_the_surface_before_the_wire_lands() -> None:
    plant = WireWinder(sensor_noise=0.0, tension_noise=0.0)
    plant.reset(seed=0)
    opt = wire_winder_optimum(plant)["left_turn"]
    # a turn that reaches the flange reports the true flatness of the edge it turns at
    for o in _wind(plant, (opt + 0.2, opt + 0.2), 10):
        assert o["dp_left"] == pytest.approx(o["edge_left"], abs=1e-9)


# -- reservoirs ---------------------------------------------------------------------------------
# the reading of 6.2.4 the profile uses (docs/machines/reservoirs.md)
THESIS_READING = {"price_levels": "targets", "uphill": False}


def test_transfer_price_is_eq_6_16() -> None:
    assert transfer_price(1.0, 0.0) == 0.0  # downhill from full to empty: free
    assert transfer_price(0.0, 1.0) == 100.0
    assert transfer_price(0.3, 0.3) == 50.0
    assert transfer_price(0.3, 0.3, scale=0.5) == 0.5


def test_external_source_only_when_both_full_or_both_empty() -> None:
    plant = Reservoirs()
    plant.reset(seed=0)
    used = 0
    for targets in [(0.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.5, 0.5)]:
        for _ in range(20):
            for o in run_trial(plant, {"target1": targets[0], "target2": targets[1]}):
                for mine, other in (("external1", "level2"), ("external2", "level1")):
                    if o[mine] > 0:
                        used += 1
                        assert o[other] == 0.0  # fed only when the other is empty too
                    elif o[mine] < 0:
                        used += 1
                        assert o[other] == 1.0  # discharged only when the other is full
    assert used > 50


def test_without_uphill_flows_water_only_leaves_the_reservoir_kept_higher() -> None:
    plant = Reservoirs(**THESIS_READING)
    plant.reset(seed=0)
    moved = fed_by_source = 0
    for _ in range(30):
        for o in run_trial(plant, {"target1": 0.2, "target2": 0.8}):
            assert o["transfer"] <= 0.0  # from reservoir 2 (kept higher) to 1 only
            moved += o["transfer"] < 0.0
            # reservoir 1 lies lower: it cannot feed 2, which turns to the source although
            # 1 is not empty
            if o["external2"] > 0 and o["level1"] > 0.0:
                fed_by_source += 1
    assert moved > 20
    assert fed_by_source > 0


def test_prices_on_targets_make_a_transfer_from_full_to_empty_free() -> None:
    plant = Reservoirs(**THESIS_READING)
    plant.reset(seed=3)
    for _ in range(30):
        trace = run_trial(plant, {"target1": 0.0, "target2": 1.0})
        # at the corner every transfer runs downhill by eq 6.16's full unit: only the
        # external source costs anything
        sourced = sum(abs(o["external1"]) + abs(o["external2"]) for o in trace)
        assert trace[-1]["cost"] <= 4.0 * sourced + 1e-9
    assert any(o["transfer"] < 0.0 for o in trace)


@pytest.mark.parametrize("options", [{}, THESIS_READING])
def test_water_balance_of_a_time_unit(options: dict[str, Any]) -> None:
    plant = Reservoirs(rain_std=0.0, **options)
    plant.reset(seed=0)
    prev = plant.step({"target1": 0.2, "target2": 0.7, "start": 1.0})
    for _ in range(10):
        o = plant.step({"target1": 0.2, "target2": 0.7, "start": 1.0})
        # rain equals demand here: only the sea and the external source change the total
        change = (o["level1"] + o["level2"]) - (prev["level1"] + prev["level2"])
        outside = o["external1"] + o["external2"] - o["sea1"] - o["sea2"]
        assert change == pytest.approx(outside, abs=1e-12)
        prev = o


def test_literal_reading_has_its_cheapest_point_at_both_full() -> None:
    # the rules as the text words them: no Nash equilibria at the corners (the page says why)
    targets, costs = reservoir_cost_map(Reservoirs(), grid=3, episodes=60, seed=1)
    assert list(targets) == [0.0, 0.5, 1.0]
    assert np.allclose(costs, costs.T, rtol=0.25)
    assert np.unravel_index(np.argmin(costs), costs.shape) == (2, 2)
    assert min(costs[0, 2], costs[2, 0]) > costs[1, 1] > costs[2, 2]


def test_thesis_reading_has_its_optima_at_one_full_one_empty() -> None:
    # Fig 6.21 as the text describes it: (0, 1) and (1, 0) cheapest, the diagonal dear
    _, costs = reservoir_cost_map(Reservoirs(**THESIS_READING), grid=3, episodes=60, seed=1)
    assert costs[0, 2] == pytest.approx(costs[2, 0], rel=0.3)
    corners = max(costs[0, 2], costs[2, 0])
    others = [costs[i, j] for i in range(3) for j in range(3) if (i, j) not in {(0, 2), (2, 0)}]
    assert corners < 0.5 * min(others)
    assert min(costs[0, 0], costs[2, 2], costs[1, 1]) > 5 * corners


# -- properties over many parameters (hypothesis) ----------------------------------------------


@settings(max_examples=40, deadline=None)
@given(slip=st.floats(0.05, 1.5), kd_eq=st.floats(0.5, 20.0), speed=st.floats(0.5, 5.0),
       wheelbase=st.floats(1.0, 5.0))
def test_eq_6_14_gains_always_place_a_triple_pole(slip: float, kd_eq: float, speed: float,
                                                  wheelbase: float) -> None:
    g = tractor_gains_from_slip(slip, kd_eq=kd_eq, speed=speed, wheelbase=wheelbase)
    a = slip * speed**2 / wheelbase
    coefficients = [1.0, a * g["kd"], a * g["kp"], a * g["ki"]]
    pole = -slip * kd_eq / (3 * wheelbase)
    # (s - pole)^3, coefficient by coefficient
    assert coefficients == pytest.approx([1.0, -3 * pole, 3 * pole**2, -(pole**3)], rel=1e-9)


_MOTOR = LinearMotor()


@settings(max_examples=40, deadline=None)
@given(a=st.floats(0.0, 0.99), more=st.floats(0.001, 0.2))
def test_a_longer_stroke_goes_farther_and_fires_no_later(a: float, more: float) -> None:
    mu = _MOTOR.friction
    b = min(1.0, a + more)
    first_a, stop_a = _MOTOR.stroke_outcome(a, mu)
    first_b, stop_b = _MOTOR.stroke_outcome(b, mu)
    assert stop_b >= stop_a
    assert first_b <= first_a
