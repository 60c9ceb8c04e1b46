"""Physics of the process plant: the models' step responses, the drive's PID and its limits."""

from __future__ import annotations

import itertools
import math
import statistics
from collections.abc import Callable, Mapping
from typing import Any

import pytest
from carlatune.drivers.sim.process import LinearProcess, Process

from carlatune.bench.references import process_simc_gains
from carlatune.errors import UsageError


def fopdt(K: float, T: float, L: float) -> Callable[[float], float]:
    return lambda t: 0.0 if t < L else K * (1.0 - math.exp(-(t - L) / T))


def sopdt(K: float, T1: float, T2: float, L: float) -> Callable[[float], float]:
    def y(t: float) -> float:
        tau = t - L
        if tau < 0:
            return 0.0
        return K * (1.0 - (T1 * math.exp(-tau / T1) - T2 * math.exp(-tau / T2)) / (T1 - T2))
    return y


def integrating(K: float, L: float, T: float = 0.0) -> Callable[[float], float]:
    def y(t: float) -> float:
        tau = max(0.0, t - L)
        return K * (tau - T * (1.0 - math.exp(-tau / T))) if T > 0 else K * tau
    return y


@pytest.mark.parametrize(("model", "params", "analytic"), [
    ("fopdt", {"K": 2.0, "T": 5.0, "L": 0.5}, fopdt(2.0, 5.0, 0.5)),
    # a dead time that is no whole number of steps: the fraction is exact too
    ("fopdt", {"K": 1.5, "T": 3.0, "L": 0.53}, fopdt(1.5, 3.0, 0.53)),
    ("sopdt", {"K": 2.0, "T1": 5.0, "T2": 1.0, "L": 0.5}, sopdt(2.0, 5.0, 1.0, 0.5)),
    ("sopdt", {"K": 0.8, "T1": 2.0, "T2": 7.0, "L": 1.27}, sopdt(0.8, 2.0, 7.0, 1.27)),
    ("integrating", {"K": 0.1, "L": 1.0}, integrating(0.1, 1.0)),
    ("integrating", {"K": 0.1, "L": 0.33, "T": 2.0}, integrating(0.1, 0.33, 2.0)),
])
def test_open_loop_step_response_matches_the_analytic_one(
        model: str, params: dict[str, float], analytic: Callable[[float], float]) -> None:
    dt = 0.05
    process = LinearProcess(model, params, dt)
    worst = 0.0
    for k in range(1, 601):
        y = process.step(1.0)  # the output held one above bias from t = 0
        worst = max(worst, abs(y - analytic(k * dt)))
    assert worst < 1e-9
    # nothing moves before the dead time is over
    process.reset()
    dead = [process.step(1.0) for _ in range(math.floor(params["L"] / dt))]
    assert all(y == 0.0 for y in dead)


def run(plant: Process, inputs: Mapping[str, float], seconds: float
        ) -> list[dict[str, float]]:
    return [plant.step(inputs) for _ in range(round(seconds / plant.dt))]


def test_the_plant_starts_at_rest_on_its_set_point() -> None:
    plant = Process(model="fopdt", K=2.0, T=5.0, L=0.5, setpoint=40.0)
    out = plant.reset(seed=0)
    assert out["pv"] == 40.0 and out["u"] == 20.0 == plant.bias
    held = plant.defaults()
    trace = run(plant, held, 60.0)
    assert all(r["pv"] == pytest.approx(40.0, abs=1e-9) for r in trace)
    assert all(r["u"] == pytest.approx(20.0, abs=1e-9) for r in trace)


@pytest.mark.parametrize(("model", "params", "form"), [
    ("fopdt", {"K": 2.0, "T": 5.0, "L": 0.5}, "parallel"),
    ("sopdt", {"K": 2.0, "T1": 5.0, "T2": 1.0, "L": 0.5}, "series"),
    ("sopdt", {"K": 2.0, "T1": 5.0, "T2": 1.0, "L": 0.5}, "parallel"),
    ("integrating", {"K": 0.1, "L": 1.0}, "ideal"),
])
def test_simc_gains_track_a_step_without_steady_state_error(
        model: str, params: dict[str, float], form: str) -> None:
    plant = Process(model=model, form=form, **params)
    plant.reset(seed=0)
    gains = process_simc_gains(plant)
    trace = run(plant, {**gains, "sp": 60.0}, 80.0)
    pv = [r["pv"] for r in trace]
    assert abs(pv[-1] - 60.0) < 1e-3
    assert max(pv) < 60.0 + 0.3 * 10.0  # SIMC overshoots little
    assert all(plant.umin <= r["u"] <= plant.umax for r in trace)


def test_the_three_forms_of_one_controller_give_one_trajectory() -> None:
    traces = []
    for form in ("parallel", "ideal", "series"):
        plant = Process(model="sopdt", K=2.0, T1=5.0, T2=1.0, L=0.5, form=form, noise=0.2)
        plant.reset(seed=4)
        gains = process_simc_gains(plant)
        traces.append([r["pv"] for r in run(plant, {**gains, "sp": 60.0}, 30.0)])
    for other in traces[1:]:
        assert max(abs(a - b) for a, b in zip(traces[0], other, strict=True)) < 1e-9


def test_proportional_control_leaves_the_classic_offset() -> None:
    # self-regulating: pv moves by K kp / (1 + K kp) of the step
    plant = Process(model="fopdt", K=2.0, T=5.0, L=0.5)
    plant.reset(seed=0)
    last = run(plant, {"kp": 1.0, "ki": 0.0, "kd": 0.0, "sp": 60.0}, 80.0)[-1]
    assert last["pv"] == pytest.approx(50.0 + 10.0 * 2.0 / 3.0, abs=1e-6)
    # integrating: the process integrates the error away by itself
    plant = Process(model="integrating", K=0.1, L=1.0)
    plant.reset(seed=0)
    last = run(plant, {"kp": 1.0, "ki": 0.0, "kd": 0.0, "sp": 60.0}, 200.0)[-1]
    assert last["pv"] == pytest.approx(60.0, abs=1e-6)


def test_the_integrating_model_ramps_at_K_per_unit_of_output() -> None:
    # a proportional loop holding the output 5 above bias for the first steps: the level
    # rises at K * 5 per second once the dead time is over, as a tank's inflow exceeding
    # its outflow
    plant = Process(model="integrating", K=0.1, L=1.0, umin=0.0, umax=55.0, bias=50.0)
    plant.reset(seed=0)
    trace = run(plant, {"kp": 100.0, "ki": 0.0, "kd": 0.0, "sp": 100.0}, 4.0)
    assert all(r["u"] == 55.0 for r in trace)  # saturated: an open loop at bias + 5
    t_pv = [((k + 1) * plant.dt, r["pv"]) for k, r in enumerate(trace)]
    after = [(t, pv) for t, pv in t_pv if t >= 1.5]
    slopes = [(b[1] - a[1]) / (b[0] - a[0]) for a, b in itertools.pairwise(after)]
    assert all(s == pytest.approx(0.1 * 5.0, rel=1e-9) for s in slopes)
    assert t_pv[-1][1] == pytest.approx(50.0 + 0.5 * (4.0 - 1.0), rel=1e-9)


def test_anti_windup_keeps_u_in_its_limits_and_recovers() -> None:
    # pv cannot pass 75 (u at 100 is 50 above the bias of 50, times K = 0.5): a set-point
    # of 90 saturates the output for a minute; the integral must not wind up meanwhile
    plant = Process(model="fopdt", K=0.5, T=5.0, L=0.5)
    plant.reset(seed=0)
    assert plant.bias == 50.0
    gains = {"kp": 2.0, "ki": 0.5, "kd": 0.0}
    saturated = run(plant, {**gains, "sp": 90.0}, 60.0)
    assert saturated[-1]["u"] == 100.0 and saturated[-1]["pv"] == pytest.approx(75.0, 1e-3)
    assert plant.pid.integral <= plant.umax  # a wound-up integral would be ~450
    back = run(plant, {**gains, "sp": 60.0}, 60.0)
    assert all(0.0 <= r["u"] <= 100.0 for r in saturated + back)
    # the output leaves its limit on the first step the error turns, not after unwinding
    assert back[0]["u"] < 100.0
    assert back[-1]["pv"] == pytest.approx(60.0, abs=1e-3)
    assert min(r["pv"] for r in back) > 60.0 - 0.5 * 15.0  # no deep undershoot


def test_derivative_on_the_measurement_does_not_kick_on_a_set_point_step() -> None:
    outputs = {}
    for derivative in ("measurement", "error"):
        plant = Process(model="fopdt", K=2.0, T=5.0, L=0.5, derivative=derivative)
        plant.reset(seed=0)
        gains = {"kp": 1.0, "ki": 0.0, "kd": 2.0}
        run(plant, {**gains, "sp": 50.0}, 1.0)
        outputs[derivative] = plant.step({**gains, "sp": 60.0})["u"]
    assert outputs["measurement"] == pytest.approx(25.0 + 1.0 * 10.0)  # kp * step only
    # on the error the filtered derivative of the step adds about kd/Tf (1 - e^-dt/Tf) step
    assert outputs["error"] > 25.0 + 10.0 * 5.0


def test_measurement_noise_is_seeded_and_has_the_asked_deviation() -> None:
    def levels(seed: int) -> list[float]:
        plant = Process(model="fopdt", K=2.0, T=5.0, L=0.5, noise=0.4)
        plant.reset(seed=seed)
        return [r["pv"] for r in run(plant, {"kp": 0.0, "ki": 0.0, "kd": 0.0,
                                             "sp": 50.0}, 250.0)]

    first = levels(7)
    assert first == levels(7) and first != levels(8)
    assert statistics.mean(first) == pytest.approx(50.0, abs=0.05)
    assert statistics.stdev(first) == pytest.approx(0.4, rel=0.05)


def test_channels_take_the_users_names_and_read_back() -> None:
    plant = Process(channels={"kp": "P_GAIN", "sp": "level_sp", "pv": "level",
                              "sp_active": "wsp"},
                    limits={"kp": [0.0, 5.0], "sp": [0.0, 80.0], "pv": [0.0, 100.0]})
    assert list(plant.inputs) == ["P_GAIN", "ki", "kd", "level_sp"]
    assert list(plant.outputs) == ["level", "u", "wsp", "P_GAIN", "ki", "kd", "level_sp"]
    assert (plant.inputs["P_GAIN"].low, plant.inputs["P_GAIN"].high) == (0.0, 5.0)
    plant.reset(seed=0)
    out = plant.step({"P_GAIN": 2.0, "ki": 0.1, "kd": 0.0, "level_sp": 70.0})
    assert out["wsp"] == 70.0 == out["level_sp"] and out["P_GAIN"] == 2.0


def test_a_transmitter_range_clips_the_measurement() -> None:
    plant = Process(model="integrating", K=1.0, L=0.0, limits={"pv": [0.0, 100.0]})
    plant.reset(seed=0)
    trace = run(plant, {"kp": 10.0, "ki": 0.0, "kd": 0.0, "sp": 100.0}, 30.0)
    assert max(r["pv"] for r in trace) == 100.0


@pytest.mark.parametrize(("options", "culprit"), [
    ({"model": "fopdt", "T1": 2.0}, "T1 is not a parameter of fopdt"),
    ({"model": "sopdt", "T2": 0.0}, "T2 must be > 0"),
    ({"model": "second-order"}, "model"),
    ({"K": -1.0}, "K must be > 0"),
    ({"L": -0.1}, "L must be >= 0"),
    ({"form": "serial"}, "did you mean 'series'"),
    ({"derivative": "pv"}, "derivative"),
    ({"umin": 10.0, "umax": 10.0}, "umin"),
    ({"noise": -1.0}, "noise"),
    ({"channels": {"kq": "x"}}, "channels.kq: unknown role"),
    ({"channels": {"kp": "sp"}}, "both named 'sp'"),
    ({"limits": {"u": [0, 1]}}, "limits.u"),
    ({"limits": {"sp": [0, 40]}}, "setpoint 50 is outside limits.sp"),
    ({"gains": {"kp": 500.0}}, "gains.kp"),
    ({"K": "two"}, "K must be a finite number"),
])
def test_a_bad_option_is_one_line_naming_it(options: dict[str, Any], culprit: str) -> None:
    with pytest.raises(UsageError, match=culprit):
        Process(**options)
