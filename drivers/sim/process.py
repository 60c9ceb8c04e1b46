"""A generic process under the PID of a drive, for dry runs of a user's own loop.

The "drive" runs its own PID, as a real one does: carlatune writes only its gains and its
set-point and reads the process value and the controller output, so a profile written for
a real drive (``trial.start: null``, the set-point stepped by ``trial.excitation``, the
reward computed from the recorded signals) runs against this plant unchanged. There is no
``start``, ``done`` or cost channel.

Process models, in deviation form around the initial steady state (``pv = setpoint`` with
the output at ``bias``), the output delayed by the dead time ``L``:

- ``fopdt``: ``K e^{-Ls} / (T s + 1)``;
- ``sopdt``: ``K e^{-Ls} / ((T1 s + 1)(T2 s + 1))``;
- ``integrating``: ``K e^{-Ls} / s``, or ``K e^{-Ls} / (s (T s + 1))`` with a lag ``T``
  (a level: ``K`` is the rise of pv per second per unit of output above ``bias``).

Each is discretized exactly for an output held over each step (zero-order hold), the dead
time included when it is not a whole number of steps, so a step response matches the
analytic one at every sample.

The controller, every ``dt`` (``e = sp - pv``)::

    parallel  u = kp e + ki integral(e) + kd dx/dt
    ideal     u = kp (e + ki integral(e) + kd dx/dt)          ki = 1/Ti, kd = Td
    series    u = kp (1 + ki/s)(1 + kd s) e                    as its parallel equivalent

where ``x`` is ``-pv`` (derivative on the measurement, the default: a set-point step kicks
nothing) or ``e`` (``derivative: error``), through a first-order filter of time constant
``Td / N`` (``Td`` the derivative time ``D / P`` of the parallel-equivalent gains: ``kd / kp``
in parallel form, ``kd`` in ideal form; ``D`` seconds when ``P`` is 0). The output is
clamped to ``[umin, umax]``. Anti-windup is conditional integration: while the error pushes
the output against a limit, the integral grows only as far as brings the output to that
limit, and it never leaves ``[umin, umax]`` itself, so the output leaves a limit as soon as
the error turns. The integral is kept in output units (as drives do), so a new integral gain
changes its rate, not the output held: gains written to a loop at rest move nothing.

Channels take the user's names (``channels: {role: name}``), with limits (``limits: {role:
[low, high]}``): inputs ``kp``, ``ki``, ``kd``, ``sp``; outputs ``pv``, ``u``, optionally
``sp_active`` (the set-point the controller works to, as a drive reports it in a status
frame: a CAN command cannot be read back), and every input read back under its own name,
as a holding register reads back what was written to it.

A drive's manual mode, where named (``channels: {mode: ..., u_manual: ...}``, both or
neither): the input ``mode`` (0 automatic, 1 manual) and the input ``u_manual``, the output
the drive holds in manual (limits ``[umin, umax]``; it holds ``bias`` until written). In
manual the PID does not act: the output is ``u_manual``, and the controller tracks it (its
integral set so that its output would be ``u_manual`` now), so that the return to
automatic starts from the output held, as a drive's bumpless transfer does.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import scipy.linalg
from carlatune.drivers.base import Channel
from carlatune.drivers.sim.plant import Plant
from carlatune.drivers.sim.trial import make_rng, require

from carlatune.names import suggest

#: model -> its parameters, required ones first; an integrating model's lag T is optional
MODELS: dict[str, tuple[str, ...]] = {
    "fopdt": ("K", "T", "L"),
    "sopdt": ("K", "T1", "T2", "L"),
    "integrating": ("K", "L", "T"),
}
OPTIONAL_PARAMETERS = {"integrating": ("T",)}
FORMS = ("parallel", "ideal", "series")
DERIVATIVES = ("measurement", "error")
INPUT_ROLES = ("kp", "ki", "kd", "sp")
#: the inputs of a drive's manual mode, present only when named (both together)
MANUAL_ROLES = ("mode", "u_manual")
OUTPUT_ROLES = ("pv", "u", "sp_active")
ROLES = (*INPUT_ROLES, *MANUAL_ROLES, *OUTPUT_ROLES)
#: the value of the ``mode`` input that is manual (0: automatic)
MANUAL = 1.0
GAIN_ROLES = ("kp", "ki", "kd")
#: the drive's register ranges, where the profile's options give none
DEFAULT_LIMITS: dict[str, tuple[float, float]] = {
    "kp": (0.0, 100.0), "ki": (0.0, 10.0), "kd": (0.0, 100.0), "sp": (0.0, 100.0),
    "pv": (-math.inf, math.inf)}
#: what the drive holds before anything is written to it
DEFAULT_GAINS: dict[str, float] = {"kp": 1.0, "ki": 0.1, "kd": 0.0}
#: each model's parameter values when the options give none
DEFAULT_PARAMETERS: dict[str, dict[str, float]] = {
    "fopdt": {"K": 1.0, "T": 10.0, "L": 1.0},
    "sopdt": {"K": 1.0, "T1": 10.0, "T2": 2.0, "L": 1.0},
    "integrating": {"K": 0.05, "L": 1.0, "T": 0.0},
}
DESCRIPTIONS = {
    "kp": "proportional gain", "ki": "integral gain", "kd": "derivative gain",
    "sp": "set-point", "pv": "process value (measured)", "u": "controller output",
    "sp_active": "set-point the controller works to",
    "mode": "operating mode (0 automatic, 1 manual)",
    "u_manual": "the output held in manual mode"}

Matrix = list[list[float]]


# -- the process ---------------------------------------------------------------------------
def state_space(model: str, p: Mapping[str, float]) -> tuple[Matrix, list[float], list[float]]:
    """``(A, B, C)`` of ``x' = A x + B v``, ``y = C x``: the model without its dead time,
    ``v`` the output above ``bias``, ``y`` the process value above the initial set-point."""
    K = p["K"]
    if model == "fopdt":
        return [[-1.0 / p["T"]]], [K / p["T"]], [1.0]
    if model == "sopdt":
        t1, t2 = p["T1"], p["T2"]
        return [[-1.0 / t1, 0.0], [1.0 / t2, -1.0 / t2]], [K / t1, 0.0], [0.0, 1.0]
    if p.get("T", 0.0) > 0:
        t = p["T"]
        return [[-1.0 / t, 0.0], [K, 0.0]], [1.0 / t, 0.0], [0.0, 1.0]
    return [[0.0]], [K], [1.0]


class LinearProcess:
    """A process model stepped exactly under a zero-order hold, with its dead time.

    The dead time is ``d`` whole steps and a fraction ``f`` of one: over each step the
    delayed output is the value of ``d + 1`` steps ago for the first ``f dt`` seconds and
    that of ``d`` steps ago for the rest, which the two input matrices weigh exactly."""

    def __init__(self, model: str, parameters: Mapping[str, float], dt: float) -> None:
        a, b, c = state_space(model, parameters)
        n = len(a)
        self.dt = dt
        self.c = c
        steps = parameters["L"] / dt
        self.whole = math.floor(steps + 1e-9)
        self.fraction = max(0.0, steps - self.whole)
        if self.fraction < 1e-9:
            self.fraction = 0.0
        phi, gamma = self._discrete(a, b, dt)
        _, gamma_late = self._discrete(a, b, (1.0 - self.fraction) * dt)
        self.phi = phi
        #: weights of the older value (first part of the step) and of the newer one
        self.gamma_early = [g - g_late for g, g_late in zip(gamma, gamma_late, strict=True)]
        self.gamma_late = gamma_late
        self.n = n
        self.reset()

    @staticmethod
    def _discrete(a: Matrix, b: Sequence[float], h: float) -> tuple[Matrix, list[float]]:
        n = len(a)
        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n] = np.asarray(a) * h
        aug[:n, n] = np.asarray(b) * h
        e = scipy.linalg.expm(aug)
        return [[float(v) for v in row] for row in e[:n, :n]], [float(v) for v in e[:n, n]]

    def reset(self) -> None:
        self.x = [0.0] * self.n
        # the output of d + 1 steps ago, ..., of this step: all at rest
        self._line: deque[float] = deque([0.0] * (self.whole + 2), maxlen=self.whole + 2)

    def output(self) -> float:
        return sum(ci * xi for ci, xi in zip(self.c, self.x, strict=True))

    def step(self, v: float) -> float:
        """Hold ``v`` (the output above bias) for one step; return the new ``y``."""
        line = self._line
        line.append(v)
        early, late = line[0], line[1]
        x, phi = self.x, self.phi
        ge, gl = self.gamma_early, self.gamma_late
        self.x = [sum(phi[i][j] * x[j] for j in range(self.n)) + ge[i] * early + gl[i] * late
                  for i in range(self.n)]
        return self.output()


# -- the controller ------------------------------------------------------------------------
def parallel_gains(form: str, kp: float, ki: float, kd: float) -> tuple[float, float, float]:
    """The proportional, integral and derivative gains of ``form`` in parallel form."""
    if form == "parallel":
        return kp, ki, kd
    if form == "ideal":
        return kp, kp * ki, kp * kd
    # series (interacting): kp (1 + ki/s)(1 + kd s) = kp (1 + ki kd) + kp ki/s + kp kd s
    return kp * (1.0 + ki * kd), kp * ki, kp * kd


class Pid:
    """The drive's PID: derivative filtered and on the measurement (or the error), output
    clamped, conditional integration; the integral kept in output units."""

    def __init__(self, *, form: str, derivative: str, N: float, umin: float, umax: float,
                 dt: float) -> None:
        self.form, self.on_error, self.N = form, derivative == "error", N
        self.umin, self.umax, self.dt = umin, umax, dt
        self.reset(0.0, 0.0)

    def reset(self, u: float, x: float) -> None:
        """At rest holding output ``u``, the differentiated signal at ``x``."""
        self.integral = u
        self.filtered = x
        self.u = u
        self._filter_for: tuple[float, float] = (math.nan, math.nan)
        self._alpha = 0.0

    def _alpha_for(self, p: float, d: float) -> float:
        """The filter's decay per step, for gains ``p``, ``d`` (cached: gains rarely
        change)."""
        if (p, d) != self._filter_for:
            td = d / p if p > 0 else d
            tf = td / self.N
            self._alpha = math.exp(-self.dt / tf) if tf > 0 else 0.0
            self._filter_for = (p, d)
        return self._alpha

    def step(self, kp: float, ki: float, kd: float, sp: float, pv: float) -> float:
        p, i, d = parallel_gains(self.form, kp, ki, kd)
        e = sp - pv
        x = e if self.on_error else -pv
        if d > 0:
            alpha = self._alpha_for(p, d)
            previous = self.filtered
            self.filtered = alpha * previous + (1.0 - alpha) * x
            rate = (self.filtered - previous) / self.dt
        else:
            # tracking, so that a derivative gain written later starts from no slope
            self.filtered, rate = x, 0.0
        others = p * e + d * rate
        candidate = self.integral + i * e * self.dt
        # conditional integration: no further into a limit the error pushes the output
        # against than up to the limit itself (and never back out of it on its own)
        if others + candidate > self.umax and e > 0:
            candidate = max(self.integral, self.umax - others)
        elif others + candidate < self.umin and e < 0:
            candidate = min(self.integral, self.umin - others)
        self.integral = min(self.umax, max(self.umin, candidate))
        u = others + self.integral
        self.u = min(self.umax, max(self.umin, u))
        return self.u

    def track(self, kp: float, ki: float, kd: float, sp: float, pv: float,
              u: float) -> float:
        """Manual mode: hold the output ``u`` (clamped), the integral set so that the
        controller's output would be ``u`` now and the derivative's filter on the signal,
        so that automatic resumes from the output held (bumpless transfer)."""
        p, _, _ = parallel_gains(self.form, kp, ki, kd)
        e = sp - pv
        self.filtered = e if self.on_error else -pv
        self.u = min(self.umax, max(self.umin, u))
        self.integral = min(self.umax, max(self.umin, self.u - p * e))
        return self.u


# -- the plant -----------------------------------------------------------------------------
def _number(plant: str, key: str, value: Any) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    require(ok and math.isfinite(float(value)), plant,
            f"{key} must be a finite number, got {value!r}")
    return float(value)


def _roles(plant: str, key: str, value: Any, allowed: Sequence[str]) -> dict[str, Any]:
    if value is None:
        return {}
    require(isinstance(value, Mapping), plant, f"{key} must be a mapping of roles, got "
                                               f"{value!r}")
    for role in value:
        require(role in allowed, plant, f"{key}.{role}: unknown role"
                                        f"{suggest(str(role), allowed)}; roles: "
                                        f"{', '.join(allowed)}")
    return dict(value)


class Process(Plant):
    name = "process"

    def __init__(self, *, model: str = "fopdt", K: float | None = None,
                 T: float | None = None, T1: float | None = None, T2: float | None = None,
                 L: float | None = None, form: str = "parallel",
                 derivative: str = "measurement", N: float = 10.0, umin: float = 0.0,
                 umax: float = 100.0, noise: float = 0.0, setpoint: float = 50.0,
                 bias: float | None = None, gains: Mapping[str, float] | None = None,
                 channels: Mapping[str, str] | None = None,
                 limits: Mapping[str, Sequence[float]] | None = None,
                 dt: float = 0.05) -> None:
        super().__init__()
        n = self.name
        require(model in MODELS, n, f"model: unknown model {model!r}{suggest(model, MODELS)}; "
                                    f"models: {', '.join(MODELS)}")
        given = {"K": K, "T": T, "T1": T1, "T2": T2, "L": L}
        for key, value in given.items():
            require(value is None or key in MODELS[model], n,
                    f"{key} is not a parameter of {model} (it takes "
                    f"{', '.join(MODELS[model])})")
        params = {**DEFAULT_PARAMETERS[model],
                  **{k: _number(n, k, v) for k, v in given.items() if v is not None}}
        require(params["K"] > 0, n, f"K must be > 0, got {params['K']!r} (a reverse-acting "
                                    "process: give its gain as positive, as the drive's action "
                                    "setting does)")
        require(params["L"] >= 0, n, f"L must be >= 0, got {params['L']!r}")
        for key in ("T", "T1", "T2"):
            if key in params:
                low_ok = params[key] >= 0 if key in OPTIONAL_PARAMETERS.get(model, ()) \
                    else params[key] > 0
                require(low_ok, n, f"{key} must be > 0, got {params[key]!r}")
        require(form in FORMS, n, f"form: unknown form {form!r}{suggest(form, FORMS)}; "
                                  f"forms: {', '.join(FORMS)}")
        require(derivative in DERIVATIVES, n,
                f"derivative: {derivative!r} is neither of {', '.join(DERIVATIVES)}")
        self.dt = _number(n, "dt", dt)
        require(self.dt > 0, n, f"dt must be > 0, got {dt!r}")
        N, umin, umax = _number(n, "N", N), _number(n, "umin", umin), _number(n, "umax", umax)
        require(N > 0, n, f"N must be > 0, got {N!r}")
        require(umin < umax, n, f"umin ({umin:g}) must be below umax ({umax:g})")
        self.noise = _number(n, "noise", noise)
        require(self.noise >= 0, n, f"noise must be >= 0, got {noise!r}")
        self.model, self.parameters, self.form = model, params, form
        self.umin, self.umax = umin, umax

        optional = ("sp_active", *MANUAL_ROLES)
        names = {r: r for r in ROLES if r not in optional}
        for role, name in _roles(n, "channels", channels, ROLES).items():
            require(isinstance(name, str) and bool(name), n,
                    f"channels.{role} must be a channel name, got {name!r}")
            names[role] = name
        named = [r for r in MANUAL_ROLES if r in names]
        require(len(named) in (0, len(MANUAL_ROLES)), n,
                f"channels: a manual mode needs both {' and '.join(MANUAL_ROLES)} (only "
                f"{', '.join(named)} is named)")
        self.manual_mode = bool(named)
        taken: dict[str, str] = {}
        for role, name in names.items():
            require(name not in taken, n, f"channels: {role} and {taken.get(name)} are both "
                                          f"named {name!r}")
            taken[name] = role
        self.names = names
        bounds = dict(DEFAULT_LIMITS)
        for role, pair in _roles(n, "limits", limits, ("kp", "ki", "kd", "sp", "pv")).items():
            ok = isinstance(pair, Sequence) and not isinstance(pair, str) and len(pair) == 2
            require(ok, n, f"limits.{role} must be [low, high], got {pair!r}")
            low, high = (_number(n, f"limits.{role}", v) for v in pair)
            require(low < high, n, f"limits.{role}: low ({low:g}) must be below high "
                                   f"({high:g})")
            bounds[role] = (low, high)
        self.bounds = bounds

        self.setpoint = _number(n, "setpoint", setpoint)
        lo, hi = bounds["sp"]
        require(lo <= self.setpoint <= hi, n, f"setpoint {self.setpoint:g} is outside "
                                              f"limits.sp [{lo:g}, {hi:g}]")
        if bias is None:
            rest = self.setpoint / params["K"]
            self_regulating = model != "integrating"
            bias = rest if self_regulating and umin < rest < umax else (umin + umax) / 2
        self.bias = _number(n, "bias", bias)
        require(umin <= self.bias <= umax, n, f"bias {self.bias:g} is outside [umin, umax]")
        held = {**DEFAULT_GAINS, **_roles(n, "gains", gains, GAIN_ROLES)}
        self.gains = {r: _number(n, f"gains.{r}", v) for r, v in held.items()}
        for role, value in self.gains.items():
            low, high = bounds[role]
            require(low <= value <= high, n, f"gains.{role} = {value:g} is outside "
                                             f"limits.{role} [{low:g}, {high:g}]")

        def channel(role: str, low: float, high: float) -> Channel:
            return Channel(names[role], "", low, high, DESCRIPTIONS[role])

        self.inputs = {names[r]: channel(r, *bounds[r]) for r in INPUT_ROLES}
        if self.manual_mode:
            self.inputs[names["mode"]] = channel("mode", 0.0, MANUAL)
            self.inputs[names["u_manual"]] = channel("u_manual", umin, umax)
        self.outputs = {names["pv"]: channel("pv", *bounds["pv"]),
                        names["u"]: channel("u", umin, umax)}
        if "sp_active" in names:
            self.outputs[names["sp_active"]] = channel("sp_active", *bounds["sp"])
        self.outputs.update(self.inputs)  # each input read back

        self.process = LinearProcess(model, params, self.dt)
        self.pid = Pid(form=form, derivative=derivative, N=N, umin=umin, umax=umax, dt=self.dt)
        self.reset(seed=None)

    def defaults(self) -> dict[str, float]:
        values = {self.names[r]: v for r, v in self.gains.items()}
        values[self.names["sp"]] = self.setpoint
        if self.manual_mode:
            values[self.names["mode"]] = 0.0
            values[self.names["u_manual"]] = self.bias
        return values

    def reset(self, *, seed: int | None = None) -> dict[str, float]:
        self._rng = make_rng(seed)
        self.process.reset()
        self._y = 0.0
        self._sp = self.setpoint
        self._held = self.defaults()
        self._pv = self._measure()
        self.pid.reset(self.bias, self._sp - self._pv if self.pid.on_error else -self._pv)
        return self._outputs()

    def _measure(self) -> float:
        pv = self.setpoint + self._y
        if self.noise:
            pv += self.noise * self._rng.gauss(0.0, 1.0)
        low, high = self.bounds["pv"]
        return min(high, max(low, pv))

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        names = self.names
        held = self._held
        for name in self.inputs:
            if name in inputs:
                held[name] = float(inputs[name])
        self._sp = held[names["sp"]]
        gains = (held[names["kp"]], held[names["ki"]], held[names["kd"]])
        if self.manual_mode and held[names["mode"]] == MANUAL:
            u = self.pid.track(*gains, self._sp, self._pv, held[names["u_manual"]])
        else:
            u = self.pid.step(*gains, self._sp, self._pv)
        self._y = self.process.step(u - self.bias)
        self._pv = self._measure()
        return self._outputs()

    def _outputs(self) -> dict[str, float]:
        names = self.names
        out = {names["pv"]: self._pv, names["u"]: self.pid.u}
        if "sp_active" in names:
            out[names["sp_active"]] = self._sp
        out.update(self._held)
        return out
