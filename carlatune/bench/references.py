"""Known optima of the tuned parameters, for benchmarks and machine pages.

Each function takes the plant (its options set the answer) and returns what a perfect tuner
would find, computed from the model rather than by search where the model allows it:
the LQR gains of the state-feedback plants (``scipy.linalg``), the stroke that puts the
linear motor's first firing at ``t0``, the tractor's true slip factor, the flat-winding
turning points, SIMC gains for the FOPDT loop and the process plant, and a Monte-Carlo map
of the reservoirs' expected cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from carlatune.bench.episode import run_episode
from carlatune.derived import tractor_gains_from_slip
from carlatune.drivers.sim.fopdt_pid import FopdtPid
from carlatune.drivers.sim.linear_motor import LinearMotor
from carlatune.drivers.sim.process import Process
from carlatune.drivers.sim.reservoirs import Reservoirs
from carlatune.drivers.sim.state_feedback import StateFeedbackPlant
from carlatune.drivers.sim.tractor import Tractor
from carlatune.drivers.sim.wire_winder import WireWinder
from carlatune.errors import UsageError


# -- state feedback: LQR ------------------------------------------------------------------------
@dataclass(frozen=True)
class LqrReference:
    """LQR gains ``(k1, k2)`` and the episode cost (eq 7.2, same bounds) each one gives."""

    continuous: tuple[float, float]
    continuous_cost: float
    discrete: tuple[float, float]
    discrete_cost: float

    @property
    def best(self) -> tuple[float, float]:
        return self.discrete if self.discrete_cost <= self.continuous_cost else self.continuous

    @property
    def best_cost(self) -> float:
        return min(self.discrete_cost, self.continuous_cost)


def _matrices(plant: StateFeedbackPlant) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    a = np.array(plant.A, dtype=float)
    b = np.array(plant.B, dtype=float).reshape(2, 1)
    q = np.diag(plant.Q)
    r = np.array([[plant.R]])
    return a, b, q, r


def lqr_reference(plant: StateFeedbackPlant) -> LqrReference:
    """The thesis's LQR (continuous time, from the model the discrete one samples) and the
    discrete-time LQR of the sampled model with the per-step cost of eq 7.2 (the exact
    infinite-horizon optimum of the sum the episode cost adds up, saturation aside)."""
    ad, bd, q, r = _matrices(plant)
    if plant.continuous is not None:
        ac = np.array(plant.continuous[0], dtype=float)
        bc = np.array(plant.continuous[1], dtype=float).reshape(2, 1)
    else:
        # the continuous model the sampled one came from (zero-order hold)
        block = np.zeros((3, 3))
        block[:2, :2], block[:2, 2:] = ad, bd
        block[2, 2] = 1.0
        generator = np.real(scipy.linalg.logm(block)) / plant.dt
        ac, bc = generator[:2, :2], generator[:2, 2:]
    pc = scipy.linalg.solve_continuous_are(ac, bc, q, r)
    kc = np.linalg.solve(r, bc.T @ pc).ravel()
    pd = scipy.linalg.solve_discrete_are(ad, bd, q, r)
    kd = np.linalg.solve(r + bd.T @ pd @ bd, bd.T @ pd @ ad).ravel()
    cont = (float(kc[0]), float(kc[1]))
    disc = (float(kd[0]), float(kd[1]))
    return LqrReference(cont, plant.episode_cost(*cont), disc, plant.episode_cost(*disc))


def best_linear_gains(plant: StateFeedbackPlant) -> tuple[tuple[float, float], float]:
    """The gains inside the input limits that minimize the episode cost itself (saturation
    and the finite horizon included), by Nelder-Mead from the best LQR gains."""
    start = lqr_reference(plant).best
    hi1, hi2 = plant.gain_limits

    def cost(k: np.ndarray) -> float:
        k1, k2 = float(np.clip(k[0], 0.0, hi1)), float(np.clip(k[1], 0.0, hi2))
        return plant.episode_cost(k1, k2)

    found = scipy.optimize.minimize(cost, np.array(start), method="Nelder-Mead",
                                    options={"xatol": 1e-4, "fatol": 1e-6})
    k1, k2 = (float(np.clip(found.x[0], 0.0, hi1)), float(np.clip(found.x[1], 0.0, hi2)))
    return (k1, k2), plant.episode_cost(k1, k2)


# -- linear motor -------------------------------------------------------------------------------
def linear_motor_optimal_stroke(plant: LinearMotor, task: str = "time",
                                target_time: float = 0.3) -> float:
    """The stroke that, at the day's friction and without trial noise, makes the sensor fire
    first at ``target_time`` (time task) or stops the element's middle in front of the
    sensor (position task)."""
    mu = plant.day_friction()
    if task == "time":
        def gap(a: float) -> float:
            return plant.stroke_outcome(a, mu)[0] - target_time
    elif task == "position":
        middle = plant.sensor_position + plant.element / 2.0

        def gap(a: float) -> float:
            return plant.stroke_outcome(a, mu)[1] - middle
    else:
        raise UsageError(f"linear motor task must be 'time' or 'position', got {task!r}")
    if gap(0.0) * gap(1.0) >= 0:
        raise UsageError(f"linear motor: no stroke in [0, 1] meets the {task} task's target")
    return float(scipy.optimize.brentq(gap, 0.0, 1.0, xtol=1e-6))


# -- tractor ------------------------------------------------------------------------------------
def tractor_reference(plant: Tractor) -> dict[str, float]:
    """The plant's true slip factor and the eq 6.14 gains it gives (the slip profile's
    optimum, up to what the PID cannot follow)."""
    gains = tractor_gains_from_slip(plant.true_slip, speed=plant.speed,
                                    wheelbase=plant.wheelbase)
    return {"slip": plant.true_slip, **gains}


# -- wire winder --------------------------------------------------------------------------------
def wire_winder_optimum(plant: WireWinder, layer: float = 0.0) -> dict[str, float]:
    """The turning points that wind flat at ``layer`` (they drift on round flanges)."""
    left, right = plant.optimal_turns(layer)
    return {"left_turn": left, "right_turn": right}


# -- FOPDT loop ---------------------------------------------------------------------------------
def fopdt_simc_gains(plant: FopdtPid, tau_c: float | None = None) -> dict[str, float]:
    """Skogestad's SIMC PI rule from the process model (``tau_c`` defaults to the dead
    time): ``Kc = tau / (K (tau_c + theta))``, ``Ti = min(tau, 4 (tau_c + theta))``."""
    theta = plant.dead_time
    tc = theta if tau_c is None else tau_c
    if tc + theta <= 0:
        raise UsageError("SIMC needs tau_c + dead time > 0")
    kc = plant.time_constant / (plant.gain * (tc + theta))
    ti = min(plant.time_constant, 4.0 * (tc + theta))
    return {"kp": kc, "ki": kc / ti, "kd": 0.0}


def fopdt_ziegler_nichols_gains(plant: FopdtPid) -> dict[str, float]:
    """The Ziegler-Nichols open-loop (reaction curve) PID rule from the process model."""
    if plant.dead_time <= 0:
        raise UsageError("Ziegler-Nichols needs a dead time > 0")
    kc = 1.2 * plant.time_constant / (plant.gain * plant.dead_time)
    ti, td = 2.0 * plant.dead_time, 0.5 * plant.dead_time
    return {"kp": kc, "ki": kc / ti, "kd": kc * td}


# -- process plant ------------------------------------------------------------------------------
def process_simc_gains(plant: Process, tau_c: float | None = None) -> dict[str, float]:
    """Skogestad's SIMC rules for the process plant's model (``tau_c`` defaults to the dead
    time), as a series PID ``Kc (1 + 1/(Ti s)) (1 + Td s)``: FOPDT ``Kc = T / (K (tau_c +
    L))``, ``Ti = min(T, 4 (tau_c + L))``; SOPDT the same with ``T1`` and ``Td = T2``;
    integrating ``Kc = 1 / (K (tau_c + L))``, ``Ti = 4 (tau_c + L)``, ``Td`` its lag. Given
    as ``kp``, ``ki``, ``kd`` in the plant's ``form``."""
    p = plant.parameters
    tc = p["L"] if tau_c is None else tau_c
    if tc + p["L"] <= 0:
        raise UsageError("SIMC needs tau_c + dead time > 0")
    closed = tc + p["L"]
    if plant.model == "integrating":
        kc, ti, td = 1.0 / (p["K"] * closed), 4.0 * closed, p.get("T", 0.0)
    else:
        lag = p["T"] if plant.model == "fopdt" else p["T1"]
        kc, ti = lag / (p["K"] * closed), min(lag, 4.0 * closed)
        td = 0.0 if plant.model == "fopdt" else p["T2"]
    if plant.form == "series":
        return {"kp": kc, "ki": 1.0 / ti, "kd": td}
    if plant.form == "ideal":
        return {"kp": kc * (1.0 + td / ti), "ki": 1.0 / (ti + td), "kd": ti * td / (ti + td)}
    return {"kp": kc * (1.0 + td / ti), "ki": kc / ti, "kd": kc * td}


# -- reservoirs ---------------------------------------------------------------------------------
def reservoir_cost_map(plant: Reservoirs, grid: int = 11, episodes: int = 100,
                       seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Mean episode cost over a ``grid`` x ``grid`` map of target pairs (rows target1,
    columns target2), ``episodes`` episodes each, common random numbers across the map."""
    if grid < 2 or episodes < 1:
        raise UsageError("reservoir cost map: grid >= 2 and episodes >= 1")
    targets = np.linspace(0.0, 1.0, grid)
    costs = np.zeros((grid, grid))
    for i, t1 in enumerate(targets):
        for j, t2 in enumerate(targets):
            plant.reset(seed=seed)
            total = 0.0
            for _ in range(episodes):
                out, _ = run_episode(plant, {"target1": float(t1), "target2": float(t2)})
                total += out["cost"]
            costs[i, j] = total / episodes
    return targets, costs
