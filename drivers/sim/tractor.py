"""The autonomous tractor of thesis section 6.2.2: a feed-forward plus PID steering loop.

Kinematics (eq 6.12, in world coordinates so that a badly tuned tractor can leave the path):
the tractor drives at constant ``speed``, its heading turns at ``kT v tan(theta) / LT`` with
the true slip factor ``kT`` (unknown to the learner) and the steering angle ``theta``, limited
to +-35 degrees and reached through a first-order hydraulic lag. Every 0.2 s the controller
measures the lateral error ``y`` (GPS), its rate ``v sin(phi)`` and its integral, and steers

    theta = atan(LT / (kT_hat R)) + Kp y + Kd y_dot + Ki y_int      (eq 6.13 + eq 6.14)

where ``kT_hat`` is the ``slip`` input and ``R`` the radius of the reference at that point.
The reference is an eight of two circles of radius ``radius`` touching at the origin, where
the curvature flips (the thesis's Fig 6.11 shows an eight but not its size). One trial is
one turn: from the origin round one circle and back (thesis: "starting in the x-axis origin,
turning, and crossing the x-axis origin again"). A positive ``y`` lies left of the path; a
positive steering angle turns the tractor right, as in eq 6.12.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from carlatune.drivers.base import Channel
from carlatune.drivers.sim.plant import Plant
from carlatune.drivers.sim.trial import DONE, START, StartEdge, channels, make_rng, require

from carlatune.errors import UsageError

STEER_LIMIT = math.radians(35.0)
TWO_PI = 2.0 * math.pi

#: defaults shared by the plant and the gain formula
SPEED = 2.0
WHEELBASE = 2.5
KD_EQ = 5.0


def tractor_gains_from_slip(slip: float, *, kd_eq: float = KD_EQ, speed: float = SPEED,
                            wheelbase: float = WHEELBASE) -> dict[str, float]:
    """PID gains of thesis eq 6.14 from a slip factor ``kT`` and the aggressiveness ``Kd_eq``.

    ``Kd = Kd_eq / v^2``, ``Kp = kT v^2 Kd^2 / (3 LT)``, ``Ki = kT^2 v^4 Kd^3 / (27 LT^2)``:
    with the true slip these put the three poles of the linearized error loop together at
    ``-kT Kd_eq / (3 LT)``. The profile writes them with ``slip`` itself (the feed-forward
    of eq 6.13 uses it too).
    """
    for key, value in (("slip", slip), ("kd_eq", kd_eq), ("speed", speed),
                       ("wheelbase", wheelbase)):
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"tractor gains: {key} must be a positive number, got {value!r}")
    kd = kd_eq / speed**2
    kp = slip * speed**2 * kd**2 / (3.0 * wheelbase)
    ki = slip**2 * speed**4 * kd**3 / (27.0 * wheelbase**2)
    return {"kp": kp, "kd": kd, "ki": ki}


def slip_gains(parameters: Mapping[str, float], options: Mapping[str, float]) -> dict[str, float]:
    """The derivation ``tractor-slip-gains`` (registered in :mod:`carlatune.derived`): the
    eq 6.14 gains from the profile's ``slip`` parameter; options ``kd_eq``, ``speed`` and
    ``wheelbase`` (the machine's constants, defaults those of this plant)."""
    unknown = sorted(set(options) - {"kd_eq", "speed", "wheelbase"})
    if unknown:
        raise UsageError(f"tractor-slip-gains: unknown option {unknown[0]!r}; known: "
                         "kd_eq, speed, wheelbase")
    if "slip" not in parameters:
        raise UsageError("tractor-slip-gains: the profile has no parameter 'slip'")
    return tractor_gains_from_slip(float(parameters["slip"]),
                                   kd_eq=float(options.get("kd_eq", KD_EQ)),
                                   speed=float(options.get("speed", SPEED)),
                                   wheelbase=float(options.get("wheelbase", WHEELBASE)))


def _wrap(angle: float) -> float:
    return (angle + math.pi) % TWO_PI - math.pi


class Tractor(Plant):
    name = "tractor"
    dt = 0.2

    def __init__(self, *, slip: float = 0.6, speed: float = SPEED, wheelbase: float = WHEELBASE,
                 radius: float = 15.0, steer_lag: float = 0.3, gps_noise: float = 0.01,
                 heading_noise: float = 0.002, slip_drift: float = 0.0,
                 integral_limit: float = 20.0, max_error: float = 10.0,
                 start_window: float = 1.0, substeps: int = 4,
                 nominal_slip: float = 0.5) -> None:
        super().__init__()
        require(0 < slip <= 1.5, self.name, f"slip must be in (0, 1.5], got {slip!r}")
        for key, value in (("speed", speed), ("wheelbase", wheelbase), ("radius", radius),
                           ("integral_limit", integral_limit), ("max_error", max_error),
                           ("nominal_slip", nominal_slip)):
            require(value > 0, self.name, f"{key} must be > 0, got {value!r}")
        for key, value in (("steer_lag", steer_lag), ("gps_noise", gps_noise),
                           ("heading_noise", heading_noise), ("slip_drift", slip_drift),
                           ("start_window", start_window)):
            require(value >= 0, self.name, f"{key} must be >= 0, got {value!r}")
        require(substeps >= 1, self.name, "substeps must be >= 1")
        self.true_slip, self.speed, self.wheelbase, self.radius = slip, speed, wheelbase, radius
        self.steer_lag, self.gps_noise, self.heading_noise = steer_lag, gps_noise, heading_noise
        self.slip_drift, self.integral_limit, self.max_error = slip_drift, integral_limit, max_error
        self.start_window, self.substeps, self.nominal_slip = (start_window, substeps,
                                                               nominal_slip)
        self.turn_time = TWO_PI * radius / speed
        # waiting for the origin (at most one turn), the turn itself, and slack
        self.trial_time = 2.0 * self.turn_time + 10.0
        self._timeout = self.trial_time
        # never farther than max_error from one of the circles centred at (0, +-radius)
        reach_x, reach_y = radius + max_error, 2.0 * radius + max_error
        self.inputs = channels(
            Channel("kp", "rad/m", 0.0, 5.0, "proportional gain on the lateral error"),
            Channel("kd", "rad s/m", 0.0, 10.0, "derivative gain on the error's rate"),
            Channel("ki", "rad/(m s)", 0.0, 2.0, "integral gain on the error's integral"),
            Channel("slip", "", 0.05, 1.5, "slip factor the feed-forward assumes (eq 6.13)"),
            START)
        self.outputs = channels(
            Channel("x", "m", -reach_x, reach_x, "east position (GPS)"),
            Channel("y", "m", -reach_y, reach_y, "north position (GPS)"),
            Channel("heading", "rad", -math.pi, math.pi, "heading, counter-clockwise from east"),
            Channel("error", "m", -max_error, max_error,
                    "lateral distance to the reference, positive to the left"),
            Channel("error_rate", "m/s", -speed, speed, "rate of the lateral error"),
            Channel("error_int", "m s", -integral_limit, integral_limit,
                    "the controller's integral of the error"),
            Channel("heading_error", "rad", -math.pi, math.pi, "heading relative to the path"),
            Channel("steer", "deg", -35.0, 35.0, "front wheel angle, positive to the right"),
            Channel("steer_command", "deg", -35.0, 35.0, "the controller's steering command"),
            Channel("turn", "", -1.0, 1.0, "+1 on the left circle of the eight, -1 on the right"),
            Channel("progress", "", 0.0, 1.0, "fraction of the current turn driven"),
            Channel("cost", "m", -max_error, max_error,
                    "mean |error| of the trial minus |error| at its beginning (-eq 6.15)"),
            Channel("area", "m^2", 0.0, math.inf, "area between path and reference this trial"),
            Channel("recoveries", "", 0.0, math.inf,
                    "times the tractor was brought back after leaving max_error"),
            DONE)
        self._edge = StartEdge()
        self.reset(seed=None)

    def defaults(self) -> dict[str, float]:
        values = tractor_gains_from_slip(self.nominal_slip, speed=self.speed,
                                         wheelbase=self.wheelbase)
        values.update(slip=self.nominal_slip, start=0.0)
        return values

    # -- the plant interface -----------------------------------------------------------------
    def reset(self, *, seed: int | None = None) -> dict[str, float]:
        self._rng = make_rng(seed)
        self._edge.reset()
        self._slip = self.true_slip
        # on the path at the origin, heading east, about to turn left
        self._px = self._py = 0.0
        self._psi = 0.0
        self._delta = 0.0
        self._cmd = 0.0
        self._turn = 1.0
        self._sweep = 0.0
        self._beta = self._angle_on(self._turn)
        gains = self.defaults()
        self._gains = (gains["kp"], gains["kd"], gains["ki"], gains["slip"])
        self._pending: tuple[float, float, float, float] | None = None
        self._yint = 0.0
        self._t = 0.0
        self._armed_at = 0.0
        self._in_trial = False
        self._started = False
        self._y0 = 0.0
        self._abs_int = 0.0
        self._area = 0.0
        self._trial_t = 0.0
        self._recoveries = 0
        self._y, self._phi = self._track()
        return self._outputs()

    def _angle_on(self, turn: float) -> float:
        return math.atan2(self._py - turn * self.radius, self._px)

    def _track(self) -> tuple[float, float]:
        """True lateral and heading errors relative to the current circle."""
        cy = self._turn * self.radius
        d = math.hypot(self._px, self._py - cy)
        y = self._turn * (self.radius - d)
        beta = math.atan2(self._py - cy, self._px)
        phi = _wrap(self._psi - (beta + self._turn * math.pi / 2.0))
        return y, phi

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        if self._edge(inputs.get("start", 0.0)):
            self._pending = (inputs.get("kp", 0.0), inputs.get("kd", 0.0),
                             inputs.get("ki", 0.0), max(0.05, inputs.get("slip", 0.05)))
            self._armed_at = self._t
            self._in_trial = False
            self._started = True
            if self._sweep * self.radius <= self.start_window * self.speed:
                self._begin()
        self._control()
        self._drive()
        crossed = self._advance_reference()
        y, _ = self._track()
        if self._in_trial:
            h = self.dt
            self._abs_int += 0.5 * (abs(self._y) + abs(y)) * h
            self._area += 0.5 * (abs(self._y) + abs(y)) * h * self.speed
            self._trial_t += h
        self._y, self._phi = y, self._track()[1]
        self._t += self.dt
        if abs(self._y) > self.max_error:
            self._recover()
        if crossed:
            if self._in_trial:
                self._in_trial = False
                self._pending = None
            elif self._pending is not None:
                self._begin()
        if self._pending is not None and self._t - self._armed_at > self._timeout:
            self._pending = None
            self._in_trial = False
        return self._outputs()

    def _begin(self) -> None:
        assert self._pending is not None
        self._gains = self._pending
        if self.slip_drift:
            self._slip = min(1.0, max(0.3, self._slip + self.slip_drift * self._rng.gauss(0, 1)))
        self._in_trial = True
        self._y0 = abs(self._y)
        self._abs_int = 0.0
        self._area = 0.0
        self._trial_t = 0.0

    def _control(self) -> None:
        kp, kd, ki, slip_hat = self._gains
        y_meas = self._y + self.gps_noise * self._rng.gauss(0.0, 1.0)
        phi_meas = self._phi + self.heading_noise * self._rng.gauss(0.0, 1.0)
        ydot = self.speed * math.sin(phi_meas)
        self._yint = min(self.integral_limit,
                         max(-self.integral_limit, self._yint + y_meas * self.dt))
        # eq 6.13: a left turn (turn = +1) needs a negative (leftward) angle
        feed_forward = -self._turn * math.atan(self.wheelbase / (slip_hat * self.radius))
        cmd = feed_forward + kp * y_meas + kd * ydot + ki * self._yint
        self._cmd = min(STEER_LIMIT, max(-STEER_LIMIT, cmd))

    def _drive(self) -> None:
        h = self.dt / self.substeps
        lag = 1.0 if self.steer_lag == 0 else 1.0 - math.exp(-h / self.steer_lag)
        gain = self._slip * self.speed / self.wheelbase
        v = self.speed
        for _ in range(self.substeps):
            self._delta += (self._cmd - self._delta) * lag
            omega = -gain * math.tan(self._delta)
            mid = self._psi + 0.5 * omega * h
            self._px += v * math.cos(mid) * h
            self._py += v * math.sin(mid) * h
            self._psi = _wrap(self._psi + omega * h)

    def _advance_reference(self) -> bool:
        """Move the reference point along; True when the tractor passes the origin."""
        beta = self._angle_on(self._turn)
        self._sweep += self._turn * _wrap(beta - self._beta)
        self._beta = beta
        if self._sweep < TWO_PI:
            return False
        self._turn = -self._turn
        self._beta = self._angle_on(self._turn)
        self._sweep = self._turn * _wrap(self._beta + self._turn * math.pi / 2.0)
        self._sweep = max(0.0, self._sweep)
        return True

    def _recover(self) -> None:
        """The operator puts a lost tractor back on the path where it left it."""
        cy = self._turn * self.radius
        beta = self._angle_on(self._turn)
        self._px = self.radius * math.cos(beta)
        self._py = cy + self.radius * math.sin(beta)
        self._psi = _wrap(beta + self._turn * math.pi / 2.0)
        self._delta = self._cmd = 0.0
        self._yint = 0.0
        self._recoveries += 1
        if self._in_trial:
            # the lost stretch counts at the error limit
            self._abs_int += self.max_error * self.dt
        self._y, self._phi = self._track()

    def _outputs(self) -> dict[str, float]:
        mean_abs = self._abs_int / self._trial_t if self._trial_t > 0 else abs(self._y)
        cost = max(-self.max_error, min(self.max_error, mean_abs - self._y0))
        return {
            "x": self._px,
            "y": self._py,
            "heading": self._psi,
            "error": self._y,
            "error_rate": self.speed * math.sin(self._phi),
            "error_int": self._yint,
            "heading_error": self._phi,
            "steer": math.degrees(self._delta),
            "steer_command": math.degrees(self._cmd),
            "turn": self._turn,
            "progress": min(1.0, max(0.0, self._sweep / TWO_PI)),
            "cost": cost if self._started else 0.0,
            "area": self._area,
            "recoveries": float(self._recoveries),
            "done": 1.0 if self._started and not self._in_trial and self._pending is None
            else 0.0,
        }
