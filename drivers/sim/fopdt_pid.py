"""A generic industrial loop: a first-order-plus-dead-time process under a parallel-form PID.

Process ``G(s) = gain e^{-dead_time s} / (time_constant s + 1)``, discretized exactly (zero
order hold) with the dead time as a delay line of whole steps. Controller, every ``dt``::

    u = kp e + ki integral(e) - kd dPV_f/dt,    clamped to [u_min, u_max]

with the derivative on the measurement (no set-point kick), filtered by a first-order lag
of ``derivative_filter`` seconds, and conditional integration as anti-windup (the integral
holds while the output is saturated in the direction the error pushes). No thesis section
describes this loop: it is the template for a user's own machine.

One trial is a step test around the operating point ``setpoint``: at the start edge the
set-point steps up by ``step``, after ``half_period`` it returns, and after twice that the
trial is done, leaving the process near where it began.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from carlatune.drivers.base import Channel
from carlatune.drivers.sim.plant import Plant
from carlatune.drivers.sim.trial import DONE, START, StartEdge, channels, make_rng, require


class FopdtPid(Plant):
    name = "fopdt-pid"
    dt = 0.1

    def __init__(self, *, gain: float = 1.0, time_constant: float = 10.0,
                 dead_time: float = 2.0, u_min: float = 0.0, u_max: float = 100.0,
                 derivative_filter: float = 1.0, step: float = 10.0,
                 half_period: float = 60.0, initial_setpoint: float = 50.0,
                 noise: float = 0.0, pv_range: tuple[float, float] = (0.0, 100.0)) -> None:
        super().__init__()
        for key, value in (("gain", gain), ("time_constant", time_constant),
                           ("half_period", half_period), ("step", step)):
            require(value > 0, self.name, f"{key} must be > 0, got {value!r}")
        for key, value in (("dead_time", dead_time), ("derivative_filter", derivative_filter),
                           ("noise", noise)):
            require(value >= 0, self.name, f"{key} must be >= 0, got {value!r}")
        require(u_min < u_max, self.name, "u_min must be below u_max")
        lo, hi = pv_range
        require(lo < hi, self.name, "pv_range must be (low, high) with low < high")
        require(lo <= initial_setpoint <= hi - step, self.name,
                "initial_setpoint (+ step) must lie inside pv_range")
        self.gain, self.time_constant, self.dead_time = gain, time_constant, dead_time
        self.u_min, self.u_max = u_min, u_max
        self.derivative_filter, self.step_size, self.half_period = (derivative_filter, step,
                                                                    half_period)
        self.initial_setpoint, self.noise, self.pv_range = initial_setpoint, noise, (lo, hi)
        self.trial_time = 2.0 * half_period
        self._delay = round(dead_time / self.dt)
        self._decay = math.exp(-self.dt / time_constant)
        self._dfilter = (0.0 if derivative_filter == 0
                         else math.exp(-self.dt / derivative_filter))
        self.inputs = channels(
            Channel("kp", "%/%", 0.0, 20.0, "proportional gain"),
            Channel("ki", "%/(% s)", 0.0, 5.0, "integral gain"),
            Channel("kd", "% s/%", 0.0, 50.0, "derivative gain"),
            Channel("setpoint", "%", lo, hi - step, "operating point of the step test"),
            START)
        self.outputs = channels(
            Channel("pv", "%", lo, hi, "process value (transmitter range)"),
            Channel("sp", "%", lo, hi, "set-point"),
            Channel("u", "%", u_min, u_max, "controller output"),
            Channel("error", "%", lo - hi, hi - lo, "set-point minus process value"),
            Channel("iae", "% s", 0.0, math.inf, "integral of |error| over this trial"),
            Channel("overshoot", "", 0.0, math.inf,
                    "largest overshoot of this trial, as a fraction of the step"),
            Channel("elapsed", "s", 0.0, self.trial_time, "time since the trial's start"),
            DONE)
        self._edge = StartEdge()
        self.reset(seed=None)

    def defaults(self) -> dict[str, float]:
        values = super().defaults()
        values["setpoint"] = self.initial_setpoint
        return values

    def reset(self, *, seed: int | None = None) -> dict[str, float]:
        self._rng = make_rng(seed)
        self._edge.reset()
        self._base = self._sp = self.initial_setpoint
        # at rest at the operating point, as if the loop had held it for long
        self._u = self._sp / self.gain
        self._u = min(self.u_max, max(self.u_min, self._u))
        self._y = self.gain * self._u
        self._line = [self._u] * self._delay
        self._head = 0
        self._integral = self._u
        self._pv_f = self._pv = self._measure()
        self._gains = (0.0, 0.0, 0.0)
        self._t = self.trial_time
        self._iae = 0.0
        self._overshoot = 0.0
        self._started = False
        return self._outputs()

    def _measure(self) -> float:
        pv = self._y
        if self.noise:
            pv += self.noise * self._rng.gauss(0.0, 1.0)
        lo, hi = self.pv_range
        return min(hi, max(lo, pv))

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        if self._edge(inputs.get("start", 0.0)):
            self._gains = (inputs.get("kp", 0.0), inputs.get("ki", 0.0), inputs.get("kd", 0.0))
            self._base = inputs.get("setpoint", self.initial_setpoint)
            self._t = 0.0
            self._iae = 0.0
            self._overshoot = 0.0
            self._started = True
            # bumpless: the integral takes over the output the loop holds now
            self._integral = self._u
        if self._started and self._t < self.trial_time:
            self._sp = self._base + (self.step_size if self._t < self.half_period else 0.0)
        else:
            self._sp = self._base
        self._control()
        self._process()
        pv = self._pv
        if self._started and self._t < self.trial_time:
            self._iae += abs(self._sp - pv) * self.dt
            # overshoot past the set-point in the direction of the step just taken
            beyond = pv - self._sp if self._t < self.half_period else self._sp - pv
            self._overshoot = max(self._overshoot, beyond / self.step_size)
            self._t = min(self.trial_time, self._t + self.dt)
        return self._outputs()

    def _control(self) -> None:
        kp, ki, kd = self._gains
        error = self._sp - self._pv
        previous = self._pv_f
        self._pv_f = self._dfilter * self._pv_f + (1.0 - self._dfilter) * self._pv
        derivative = (self._pv_f - previous) / self.dt
        candidate = self._integral + ki * error * self.dt
        u = kp * error + candidate - kd * derivative
        saturated_high = u > self.u_max and error > 0
        saturated_low = u < self.u_min and error < 0
        if not (saturated_high or saturated_low):
            self._integral = candidate
        u = kp * error + self._integral - kd * derivative
        self._u = min(self.u_max, max(self.u_min, u))

    def _process(self) -> None:
        if self._delay:
            delayed = self._line[self._head]
            self._line[self._head] = self._u
            self._head = (self._head + 1) % self._delay
        else:
            delayed = self._u
        self._y = self._decay * self._y + (1.0 - self._decay) * self.gain * delayed
        self._pv = self._measure()

    def _outputs(self) -> dict[str, float]:
        return {
            "pv": self._pv,
            "sp": self._sp,
            "u": self._u,
            "error": self._sp - self._pv,
            "iae": self._iae,
            "overshoot": self._overshoot,
            "elapsed": self._t if self._started else 0.0,
            "done": 1.0 if self._started and self._t >= self.trial_time else 0.0,
        }
