"""The autonomous tractor of thesis section 6.2.2: a feed-forward plus PID steering loop.

Kinematics (eq 6.12, in world coordinates so that a badly tuned tractor can leave the path):
the tractor drives at constant ``speed``, its heading turns at ``kT v tan(theta) / LT`` with
the true slip factor ``kT`` (unknown to the learner) and the steering angle ``theta``, limited
to +-35 degrees and reached through a first-order hydraulic lag. Every 0.2 s the controller
measures the lateral error ``y`` (GPS), its rate ``v sin(phi)`` and its integral, and steers

    theta = atan(LT / (kT_hat R)) + Kp y + Kd y_dot + Ki y_int      (eq 6.13 + eq 6.14)

where ``kT_hat`` is the ``slip`` input and ``R`` the radius of the reference at that point
(none on a straight). The reference is an eight as a field's headlands give one: two loops of
radius ``radius`` joined by two straights that cross at the origin (the thesis's Fig 6.11
shows an eight but not its size; its chapter 7 has the tractor "going straight" between the
turns). One trial is one turn: from the origin along a straight, round one loop and back
along the other straight (thesis: "starting in the x-axis origin, turning, and crossing the
x-axis origin again"), so each trial begins where the path is straight and the previous
turn's error has died away. ``straight = 0`` gives two circles touching at the origin.
A positive ``y`` lies left of the path; a positive steering angle turns the tractor right,
as in eq 6.12.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from carlatune.drivers.base import Channel
from carlatune.drivers.sim.plant import Plant
from carlatune.drivers.sim.trial import DONE, START, StartEdge, channels, make_rng, require

from carlatune.derived import SPEED, WHEELBASE, tractor_gains_from_slip

STEER_LIMIT = math.radians(35.0)
TWO_PI = 2.0 * math.pi

def _wrap(angle: float) -> float:
    return (angle + math.pi) % TWO_PI - math.pi


class EightPath:
    """One turn of the eight, in the frame of a left turn (the right turn is its mirror image,
    y -> -y): a straight of length ``straight`` from the origin, the loop of radius ``radius``
    round the centre ``(0, d)``, and the straight back to the origin, which the next turn
    continues. The two straights cross at the origin at the angle ``2 beta``; with
    ``straight = 0`` the eight is two circles touching at the origin."""

    def __init__(self, radius: float, straight: float) -> None:
        self.radius, self.straight = radius, straight
        self.centre = math.hypot(radius, straight)
        self.beta = math.atan2(straight, radius)
        cb, sb = math.cos(self.beta), math.sin(self.beta)
        self.sweep = TWO_PI - 2.0 * self.beta
        self.arc_start = self.beta - math.pi / 2.0
        # (origin, direction) of the two straights
        self.lines = (((0.0, 0.0), (cb, sb)), ((-straight * cb, straight * sb), (cb, -sb)))
        self.length = 2.0 * straight + radius * self.sweep

    def line_track(self, index: int, x: float, y: float, psi: float) -> tuple[float, float, float]:
        """Distance driven along straight ``index``, lateral error (left positive) and
        heading error of the pose ``(x, y, psi)``."""
        (ax, ay), (ux, uy) = self.lines[index]
        s = (x - ax) * ux + (y - ay) * uy
        lateral = ux * (y - ay) - uy * (x - ax)
        return s, lateral, _wrap(psi - math.atan2(uy, ux))

    def arc_angle(self, x: float, y: float) -> float:
        return math.atan2(y - self.centre, x)

    def arc_track(self, x: float, y: float, psi: float) -> tuple[float, float]:
        """Lateral and heading errors relative to the loop (counter-clockwise)."""
        lateral = self.radius - math.hypot(x, y - self.centre)
        return lateral, _wrap(psi - (self.arc_angle(x, y) + math.pi / 2.0))

    def point(self, segment: int, along: float) -> tuple[float, float, float]:
        """The pose on the path ``along`` metres into ``segment`` (0, 1 the loop, 2)."""
        if segment == 1:
            angle = self.arc_start + along / self.radius
            return (self.radius * math.cos(angle), self.centre + self.radius * math.sin(angle),
                    _wrap(angle + math.pi / 2.0))
        (ax, ay), (ux, uy) = self.lines[segment // 2]
        return ax + along * ux, ay + along * uy, math.atan2(uy, ux)


class Tractor(Plant):
    name = "tractor"
    dt = 0.2

    def __init__(self, *, slip: float = 0.6, speed: float = SPEED, wheelbase: float = WHEELBASE,
                 radius: float = 15.0, straight: float = 60.0, steer_lag: float = 0.1,
                 gps_noise: float = 0.01, heading_noise: float = 0.002,
                 slip_drift: float = 0.0, integral_limit: float = 20.0,
                 max_error: float = 10.0, start_window: float = 1.0, substeps: int = 4,
                 nominal_slip: float = 0.5) -> None:
        super().__init__()
        require(0 < slip <= 1.5, self.name, f"slip must be in (0, 1.5], got {slip!r}")
        for key, value in (("speed", speed), ("wheelbase", wheelbase), ("radius", radius),
                           ("integral_limit", integral_limit), ("max_error", max_error),
                           ("nominal_slip", nominal_slip)):
            require(value > 0, self.name, f"{key} must be > 0, got {value!r}")
        for key, value in (("straight", straight), ("steer_lag", steer_lag),
                           ("gps_noise", gps_noise), ("heading_noise", heading_noise),
                           ("slip_drift", slip_drift), ("start_window", start_window)):
            require(value >= 0, self.name, f"{key} must be >= 0, got {value!r}")
        require(substeps >= 1, self.name, "substeps must be >= 1")
        self.true_slip, self.speed, self.wheelbase, self.radius = slip, speed, wheelbase, radius
        self.straight = straight
        self.steer_lag, self.gps_noise, self.heading_noise = steer_lag, gps_noise, heading_noise
        self.slip_drift, self.integral_limit, self.max_error = slip_drift, integral_limit, max_error
        self.start_window, self.substeps, self.nominal_slip = (start_window, substeps,
                                                               nominal_slip)
        self.path = EightPath(radius, straight)
        self.turn_time = self.path.length / speed
        # waiting for the origin (at most one turn), the turn itself, and slack
        self.trial_time = 2.0 * self.turn_time + 10.0
        self._timeout = self.trial_time
        # never farther than max_error from the loops centred at (0, +-centre) or the straights
        reach_x, reach_y = radius + max_error, self.path.centre + radius + max_error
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
            Channel("turn", "", -1.0, 1.0, "+1 on the left loop of the eight, -1 on the right"),
            Channel("progress", "", 0.0, 1.0, "fraction of the current turn driven"),
            Channel("cost", "m", -max_error, max_error,
                    "mean |error| of the trial minus |error| at its beginning (-eq 6.15)"),
            Channel("area", "m^2", 0.0, math.inf, "area between path and reference this trial"),
            Channel("recoveries", "", 0.0, math.inf,
                    "times the operator brought the tractor back (lost, or a turn too long)"),
            DONE,
            # last, so that the registers and frames of the channels above keep their places
            Channel("curvature", "1/m", -1.0 / radius, 1.0 / radius,
                    "curvature of the reference here, positive to the left"))
        self._edge = StartEdge()
        self.reset(seed=None)

    def defaults(self) -> dict[str, float]:
        values = tractor_gains_from_slip(self.nominal_slip, speed=self.speed,
                                         wheelbase=self.wheelbase)
        values.update(slip=self.nominal_slip, start=0.0)
        return values

    # -- the plant interface -----------------------------------------------------------------
    @property
    def initial_error(self) -> float:
        """|y_k0| of eq 6.15: the cross-track error when the current (or last) turn began."""
        return self._y0

    def reset(self, *, seed: int | None = None) -> dict[str, float]:
        self._rng = make_rng(seed)
        self._edge.reset()
        self._slip = self.true_slip
        # on the path at the origin, about to drive the left turn
        self._turn = 1.0
        self._px, self._py, self._psi = self.path.point(0, 0.0)
        self._delta = 0.0
        self._cmd = 0.0
        self._segment = 0
        self._along = 0.0
        self._beta = 0.0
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
        self._lost = False
        self._advance_reference()
        self._y, self._phi = self._track()
        return self._outputs()

    def _local(self) -> tuple[float, float, float]:
        """The pose in the frame of a left turn (mirrored for a right one)."""
        return self._px, self._turn * self._py, self._turn * self._psi

    def _track(self) -> tuple[float, float]:
        """True lateral and heading errors relative to the current segment of the path."""
        x, y, psi = self._local()
        if self._segment == 1:
            lateral, phi = self.path.arc_track(x, y, psi)
        else:
            _, lateral, phi = self.path.line_track(self._segment // 2, x, y, psi)
        return self._turn * lateral, self._turn * phi

    def _distance(self) -> float:
        """Metres of the current turn driven (the projection on the path)."""
        p = self.path
        if self._segment == 0:
            return self._along
        if self._segment == 1:
            return p.straight + self._along * p.radius
        return p.straight + p.radius * p.sweep + self._along

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        if self._edge(inputs.get("start", 0.0)):
            self._pending = (inputs.get("kp", 0.0), inputs.get("kd", 0.0),
                             inputs.get("ki", 0.0), max(0.05, inputs.get("slip", 0.05)))
            self._armed_at = self._t
            self._in_trial = False
            self._started = True
            if self._distance() <= self.start_window * self.speed:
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
            self._abandon()
        return self._outputs()

    def _begin(self) -> None:
        assert self._pending is not None
        self._gains = self._pending
        if self.slip_drift:
            self._slip = min(1.0, max(0.3, self._slip + self.slip_drift * self._rng.gauss(0, 1)))
        self._in_trial = True
        self._lost = False
        self._y0 = abs(self._y)
        self._abs_int = 0.0
        self._area = 0.0
        self._trial_t = 0.0

    def _curvature(self) -> float:
        return self._turn / self.radius if self._segment == 1 else 0.0

    def _control(self) -> None:
        kp, kd, ki, slip_hat = self._gains
        y_meas = self._y + self.gps_noise * self._rng.gauss(0.0, 1.0)
        phi_meas = self._phi + self.heading_noise * self._rng.gauss(0.0, 1.0)
        ydot = self.speed * math.sin(phi_meas)
        self._yint = min(self.integral_limit,
                         max(-self.integral_limit, self._yint + y_meas * self.dt))
        # eq 6.13 with the radius of the reference here (none on a straight); a left turn
        # (curvature > 0) needs a negative (leftward) angle
        feed_forward = -math.atan(self.wheelbase * self._curvature() / slip_hat)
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
        """Move the reference point along, segment by segment; True when the tractor passes
        the origin (the end of a turn)."""
        p = self.path
        crossed = False
        for _ in range(4):  # at most: the rest of a straight, a zero-length one, a new turn
            x, y, psi = self._local()
            if self._segment == 1:
                angle = p.arc_angle(x, y)
                self._along += _wrap(angle - self._beta)
                self._beta = angle
                if self._along < p.sweep:
                    break
                self._segment, self._along = 2, 0.0
                continue
            along, _, _ = p.line_track(self._segment // 2, x, y, psi)
            self._along = max(0.0, along)
            if along < p.straight:
                break
            if self._segment == 0:
                self._segment = 1
                self._beta = p.arc_angle(x, y)
                self._along = max(0.0, _wrap(self._beta - p.arc_start))
                continue
            self._turn = -self._turn
            self._segment, self._along = 0, 0.0
            crossed = True
        return crossed

    def _put_back(self, along: float) -> None:
        """The operator sets the tractor on the path ``along`` metres into the current
        segment, wheels straight and the controller's integral cleared."""
        x, y, psi = self.path.point(self._segment, along)
        self._px, self._py, self._psi = x, self._turn * y, _wrap(self._turn * psi)
        if self._segment == 1:
            self._beta = self.path.arc_angle(x, y)
        self._delta = self._cmd = 0.0
        self._yint = 0.0
        self._recoveries += 1
        self._y, self._phi = self._track()

    def _recover(self) -> None:
        """The operator puts a lost tractor back on the path where it left it."""
        if self._in_trial:
            # the lost stretch counts at the error limit
            self._abs_int += self.max_error * self.dt
        p = self.path
        self._put_back(self._along * p.radius if self._segment == 1 else self._along)

    def _abandon(self) -> None:
        """A turn not ended in the time of two, or one whose gains never took over: the
        tractor circles off the path, never farther than ``max_error`` (so never recovered)
        and never back at the origin, where new gains would begin. The operator stops it
        and drives it to the origin, where the next turn begins; the trial counts as a lost
        turn, at the error limit (not with the last turn's cost, which a trial that never
        began would otherwise report again)."""
        self._pending = None
        self._in_trial = False
        self._lost = True
        self._segment, self._along, self._beta = 0, 0.0, 0.0
        self._put_back(0.0)

    def _outputs(self) -> dict[str, float]:
        mean_abs = self._abs_int / self._trial_t if self._trial_t > 0 else abs(self._y)
        cost = max(-self.max_error, min(self.max_error, mean_abs - self._y0))
        area = self._area
        if self._lost:
            cost, area = self.max_error, max(area, self.max_error * self.path.length)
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
            "progress": min(1.0, max(0.0, self._distance() / self.path.length)),
            "curvature": self._curvature(),
            "cost": cost if self._started else 0.0,
            "area": area,
            "recoveries": float(self._recoveries),
            "done": 1.0 if self._started and not self._in_trial and self._pending is None
            else 0.0,
        }
