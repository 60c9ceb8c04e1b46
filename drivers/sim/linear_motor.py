"""The linear motor of thesis section 6.2.1: a mass punched along a guide, one discrete sensor.

A constant force ``force`` pushes the mass for ``stroke * max_stroke_time`` seconds (the
normalized action of the thesis, in [0, 1]); after that the mass slides under Coulomb and
viscous friction until it stops. The friction coefficient is unknown to the learner and
stochastic: each trial draws it around the day's value, and the day's value drifts (a new
day every ``trials_per_day`` trials, or one day per seed). One sensor fires while the 1 cm
element attached to the mass is in front of it. The thesis gives no model: masses, forces
and friction here are plausible values chosen so that the optimal actions fall where the
thesis's reward plots put them (position task near 0.4); see docs/machines/linear-motor.md.
"""

from __future__ import annotations

from collections.abc import Mapping

from carlatune.drivers.base import Channel
from carlatune.drivers.sim.plant import Plant
from carlatune.drivers.sim.trial import DONE, START, StartEdge, channels, make_rng, require

GRAVITY = 9.81


class LinearMotor(Plant):
    name = "linear-motor"
    dt = 0.01

    def __init__(self, *, mass: float = 1.0, force: float = 20.0, max_stroke_time: float = 0.2,
                 friction: float = 0.3, viscous: float = 0.5, friction_noise: float = 0.01,
                 day_drift: float = 0.03, trials_per_day: int = 0,
                 sensor_position: float = 0.31, element: float = 0.01,
                 guide_length: float = 1.5, window: float = 4.0,
                 substeps: int = 10) -> None:
        super().__init__()
        for key, value in (("mass", mass), ("force", force), ("max_stroke_time", max_stroke_time),
                           ("friction", friction), ("element", element), ("window", window),
                           ("guide_length", guide_length)):
            require(value > 0, self.name, f"{key} must be > 0, got {value!r}")
        for key, value in (("viscous", viscous), ("friction_noise", friction_noise),
                           ("day_drift", day_drift)):
            require(value >= 0, self.name, f"{key} must be >= 0, got {value!r}")
        require(trials_per_day >= 0, self.name, "trials_per_day must be >= 0")
        require(substeps >= 1, self.name, "substeps must be >= 1")
        require(0 < sensor_position < guide_length - element, self.name,
                "sensor_position must lie on the guide")
        self.mass, self.force, self.max_stroke_time = mass, force, max_stroke_time
        self.friction, self.viscous = friction, viscous
        self.friction_noise, self.day_drift, self.trials_per_day = (friction_noise, day_drift,
                                                                    trials_per_day)
        self.sensor_position, self.element = sensor_position, element
        self.guide_length, self.window, self.substeps = guide_length, window, substeps
        self.trial_time = window
        self.inputs = channels(
            Channel("stroke", "", 0.0, 1.0, "stroke length, normalized (thesis action)"),
            START)
        self.outputs = channels(
            Channel("position", "m", 0.0, guide_length, "position of the mass on the guide"),
            # the motor alone could not make it faster, friction only slows it
            Channel("velocity", "m/s", 0.0, force / mass * max_stroke_time, "speed of the mass"),
            Channel("motor", "", 0.0, 1.0, "1 while the motor pushes"),
            Channel("sensor", "", 0.0, 1.0, "1 if the sensor fired during the last step"),
            Channel("first_fire_time", "s", 0.0, window,
                    "time from start to the first firing (the window's length if none yet)"),
            Channel("fire_fraction", "", 0.0, 1.0,
                    "fraction of the window during which the sensor has fired"),
            Channel("elapsed", "s", 0.0, window, "time since the trial's start"),
            DONE)
        self._edge = StartEdge()
        self.reset(seed=None)

    # -- the physics, shared with the reference solution ------------------------------------
    def day_friction(self) -> float:
        """The day's friction coefficient (trials scatter around it by ``friction_noise``)."""
        return self._day_mu

    def stroke_outcome(self, stroke: float, mu: float) -> tuple[float, float]:
        """Noise-free (first firing time or ``window``, stopping position) of one stroke."""
        x = v = t = 0.0
        first = self.window
        h = self.dt / self.substeps
        stroke_end = stroke * self.max_stroke_time
        while t < self.window:
            x0 = x
            x, v = self._interval(x, v, t, stroke_end, mu, h)
            t += h
            if first == self.window and x0 < self.sensor_position <= x:
                first = t - h + h * (self.sensor_position - x0) / (x - x0)
            if v == 0.0 and t >= stroke_end:
                break
        return first, x

    def _interval(self, x: float, v: float, t: float, stroke_end: float, mu: float,
                  h: float) -> tuple[float, float]:
        """Advance ``h`` seconds from time ``t``, splitting the interval where the stroke
        ends so that the stroke length is not quantized to the integration step."""
        if t + h <= stroke_end:
            return self._substep(x, v, True, mu, h)
        if t < stroke_end:
            x, v = self._substep(x, v, True, mu, stroke_end - t)
            return self._substep(x, v, False, mu, t + h - stroke_end)
        return self._substep(x, v, False, mu, h)

    def _substep(self, x: float, v: float, pushing: bool, mu: float,
                 h: float) -> tuple[float, float]:
        accel = -mu * GRAVITY - self.viscous * v / self.mass
        if pushing:
            accel += self.force / self.mass
        elif v <= 0.0:
            return x, 0.0
        v_new = v + accel * h
        if v_new <= 0.0:
            # stops inside the substep: travel v^2 / (2 |a|) at constant deceleration
            x += v * v / (-2.0 * accel) if accel < 0 else 0.0
            v_new = 0.0
        else:
            x += 0.5 * (v + v_new) * h
        if x >= self.guide_length:
            return self.guide_length, 0.0
        return x, v_new

    # -- the plant interface -----------------------------------------------------------------
    def reset(self, *, seed: int | None = None) -> dict[str, float]:
        self._rng = make_rng(seed)
        self._edge.reset()
        self._trials = 0
        self._day_mu = self._draw_day()
        self._mu = self._day_mu
        self._x = self._v = 0.0
        self._t = self.window
        self._stroke_end = 0.0
        self._first = self.window
        self._fired = 0.0
        self._sensor = 0.0
        self._started = False
        return self._outputs()

    def _draw_day(self) -> float:
        return self.friction * max(0.2, 1.0 + self.day_drift * self._rng.gauss(0.0, 1.0))

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        if self._edge(inputs.get("start", 0.0)):
            self._begin(inputs.get("stroke", 0.0))
        self._sensor = 0.0
        if self._t < self.window:
            self._advance()
        return self._outputs()

    def _begin(self, stroke: float) -> None:
        if self.trials_per_day and self._trials and self._trials % self.trials_per_day == 0:
            self._day_mu = self._draw_day()
        self._trials += 1
        self._mu = self._day_mu * max(0.2, 1.0 + self.friction_noise * self._rng.gauss(0.0, 1.0))
        # the machine homes the mass before each stroke
        self._x = self._v = 0.0
        self._t = 0.0
        self._stroke_end = min(1.0, max(0.0, stroke)) * self.max_stroke_time
        self._first = self.window
        self._fired = 0.0
        self._started = True

    def _advance(self) -> None:
        lo, hi = self.sensor_position, self.sensor_position + self.element
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            if self._t >= self.window:
                break
            x0 = self._x
            pushing = self._t < self._stroke_end
            if self._v == 0.0 and not pushing:
                # at rest: the rest of the step is spent where the mass stands
                rest = min(self.window - self._t, self.dt - _ * h)
                if lo <= x0 <= hi:
                    self._fired += rest
                    self._sensor = 1.0
                self._t += rest
                break
            self._x, self._v = self._interval(x0, self._v, self._t, self._stroke_end,
                                              self._mu, h)
            x1 = self._x
            if x1 > x0:
                overlap = min(x1, hi) - max(x0, lo)
                if overlap > 0.0:
                    self._fired += h * overlap / (x1 - x0)
                    self._sensor = 1.0
                if self._first == self.window and x0 < lo <= x1:
                    self._first = self._t + h * (lo - x0) / (x1 - x0)
            elif lo <= x1 <= hi:
                self._fired += h
                self._sensor = 1.0
            self._t += h
        self._t = min(self._t, self.window)

    def _outputs(self) -> dict[str, float]:
        return {
            "position": self._x,
            "velocity": self._v,
            "motor": 1.0 if self._t < self._stroke_end else 0.0,
            "sensor": self._sensor,
            "first_fire_time": self._first,
            "fire_fraction": min(1.0, self._fired / self.window),
            "elapsed": self._t if self._started else 0.0,
            "done": 1.0 if self._started and self._t >= self.window else 0.0,
        }
