"""A linear two-state system under tuned state feedback ``u = -K (x - x_g)``, one episode per
trial, scored by the quadratic cost of thesis eq 7.2. The double integrator (7.1.1) and the
DC motor (7.1.2) are instances.

The thesis learns these policies state by state (MSCARLA); here the learner tunes the two
gains of a linear policy per episode, whose optimum is the LQR. The episode cost is the
plain sum of the stage costs ``e'Qe + u'Ru`` (with the state before the step, as eq 7.2),
plus ``penalty`` when the state leaves its bounds (which ends the episode) where the thesis
penalizes that; otherwise the state saturates at its bounds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from carlatune.drivers.base import Channel
from carlatune.drivers.sim.plant import Plant
from carlatune.drivers.sim.trial import DONE, START, StartEdge, channels, make_rng, require

Matrix2 = tuple[tuple[float, float], tuple[float, float]]
Vector2 = tuple[float, float]


class StateFeedbackPlant(Plant):
    """Discrete ``x' = A x + B u`` with ``|u| <= u_max`` and box bounds on the state."""

    #: x' = A x + B u, per step of dt
    A: Matrix2 = ((1.0, 0.0), (0.0, 1.0))
    B: Vector2 = (0.0, 0.0)
    #: the continuous-time model (A_c, B_c) the discrete one comes from, where it is not the
    #: zero-order hold of (A, B) (None: recover it from (A, B) as a zero-order hold)
    continuous: tuple[Matrix2, Vector2] | None = None
    Q: Vector2 = (1.0, 1.0)
    R: float = 1.0
    x0: Vector2 = (0.0, 0.0)
    goal: Vector2 = (0.0, 0.0)
    #: box bounds on each state component
    bounds: tuple[Vector2, Vector2] = ((-1.0, 1.0), (-1.0, 1.0))
    u_max: float = 1.0
    horizon: int = 100
    #: goal reached when the Euclidean distance to it falls below this
    epsilon: float = 1e-3
    #: True: leaving the bounds costs ``penalty`` and ends the episode; False: saturate
    penalize_bounds: bool = True
    state_names: tuple[str, str] = ("x1", "x2")
    state_units: tuple[str, str] = ("", "")
    input_name: str = "u"
    input_unit: str = ""
    gain_limits: tuple[float, float] = (10.0, 10.0)

    def __init__(self, *, penalty: float = 50.0, process_noise: float = 0.0) -> None:
        super().__init__()
        require(penalty >= 0, self.name, f"penalty must be >= 0, got {penalty!r}")
        require(process_noise >= 0, self.name,
                f"process_noise must be >= 0, got {process_noise!r}")
        self.penalty = penalty
        self.process_noise = process_noise
        self.trial_time = self.horizon * self.dt
        n1, n2 = self.state_names
        u1, u2 = self.state_units
        (lo1, hi1), (lo2, hi2) = self.bounds
        # a penalized state is reported where it left the box: allow one step beyond it
        margin1 = margin2 = 0.0
        if self.penalize_bounds:
            margin1, margin2 = self._one_step_reach()
        self.inputs = channels(
            Channel("k1", "", 0.0, self.gain_limits[0], f"feedback gain on {n1}"),
            Channel("k2", "", 0.0, self.gain_limits[1], f"feedback gain on {n2}"),
            START)
        self.outputs = channels(
            Channel(n1, u1, lo1 - margin1, hi1 + margin1, f"state {n1}"),
            Channel(n2, u2, lo2 - margin2, hi2 + margin2, f"state {n2}"),
            Channel(self.input_name, self.input_unit, -self.u_max, self.u_max,
                    "control effort applied in the last step"),
            Channel("cost", "", 0.0, math.inf, "episode cost so far (eq 7.2 summed, penalties)"),
            Channel("steps", "", 0.0, float(self.horizon), "decision steps of this episode"),
            DONE)
        self._edge = StartEdge()
        self.reset(seed=None)

    def _one_step_reach(self) -> tuple[float, float]:
        (lo1, hi1), (lo2, hi2) = self.bounds
        m1 = max(abs(lo1), abs(hi1))
        m2 = max(abs(lo2), abs(hi2))
        (a11, a12), (a21, a22) = self.A
        b1, b2 = self.B
        reach1 = abs(a11 - 1) * m1 + abs(a12) * m2 + abs(b1) * self.u_max
        reach2 = abs(a21) * m1 + abs(a22 - 1) * m2 + abs(b2) * self.u_max
        slack = 6.0 * self.process_noise
        return reach1 + slack, reach2 + slack

    # -- one decision step, shared by the plant and the reference solutions ----------------------
    def policy(self, x1: float, x2: float, k1: float, k2: float) -> float:
        u = -(k1 * (x1 - self.goal[0]) + k2 * (x2 - self.goal[1]))
        return max(-self.u_max, min(self.u_max, u))

    def transition(self, x1: float, x2: float, u: float,
                   noise: Vector2 = (0.0, 0.0)) -> tuple[float, float, float, bool]:
        """Next state, stage cost of (x, u), and whether the episode ends here."""
        e1, e2 = x1 - self.goal[0], x2 - self.goal[1]
        stage = self.Q[0] * e1 * e1 + self.Q[1] * e2 * e2 + self.R * u * u
        (a11, a12), (a21, a22) = self.A
        n1 = a11 * x1 + a12 * x2 + self.B[0] * u + noise[0]
        n2 = a21 * x1 + a22 * x2 + self.B[1] * u + noise[1]
        (lo1, hi1), (lo2, hi2) = self.bounds
        outside = not (lo1 <= n1 <= hi1 and lo2 <= n2 <= hi2)
        if outside and self.penalize_bounds:
            return n1, n2, stage + self.penalty, True
        if outside:
            n1, n2 = min(hi1, max(lo1, n1)), min(hi2, max(lo2, n2))
        reached = math.hypot(n1 - self.goal[0], n2 - self.goal[1]) < self.epsilon
        return n1, n2, stage, reached

    def episode_cost(self, k1: float, k2: float) -> float:
        """The noise-free episode cost of the gains (what a trial's ``cost`` ends at)."""
        x1, x2 = self.x0
        total = 0.0
        for _ in range(self.horizon):
            u = self.policy(x1, x2, k1, k2)
            x1, x2, stage, end = self.transition(x1, x2, u)
            total += stage
            if end:
                break
        return total

    # -- the plant interface -----------------------------------------------------------------
    def reset(self, *, seed: int | None = None) -> dict[str, float]:
        self._rng = make_rng(seed)
        self._edge.reset()
        self._x1, self._x2 = self.x0
        self._k1 = self._k2 = 0.0
        self._u = 0.0
        self._cost = 0.0
        self._steps = 0
        self._running = False
        self._started = False
        return self._outputs()

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        if self._edge(inputs.get("start", 0.0)):
            self._k1, self._k2 = inputs.get("k1", 0.0), inputs.get("k2", 0.0)
            self._x1, self._x2 = self.x0
            self._cost = 0.0
            self._steps = 0
            self._running = self._started = True
        if self._running:
            u = self.policy(self._x1, self._x2, self._k1, self._k2)
            noise = (0.0, 0.0)
            if self.process_noise:
                noise = (self.process_noise * self._rng.gauss(0.0, 1.0),
                         self.process_noise * self._rng.gauss(0.0, 1.0))
            self._x1, self._x2, stage, end = self.transition(self._x1, self._x2, u, noise)
            self._u = u
            self._cost += stage
            self._steps += 1
            if end or self._steps >= self.horizon:
                self._running = False
                if self.penalize_bounds:
                    # the machine is stopped at the bound it hit, as a limit switch would
                    (lo1, hi1), (lo2, hi2) = self.bounds
                    self._x1 = min(hi1, max(lo1, self._x1))
                    self._x2 = min(hi2, max(lo2, self._x2))
        else:
            self._u = 0.0
        return self._outputs()

    def _outputs(self) -> dict[str, float]:
        n1, n2 = self.state_names
        return {
            n1: self._x1,
            n2: self._x2,
            self.input_name: self._u,
            "cost": self._cost,
            "steps": float(self._steps),
            "done": 1.0 if self._started and not self._running else 0.0,
        }
