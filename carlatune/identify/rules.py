"""The classic tuning rules, from a process model to controller gains.

Each rule gives ``Kc``, ``Ti``, ``Td`` of the ideal form ``Kc (1 + 1/(Ti s) + Td s)`` or,
where its source states it so (SIMC's PID), of the series form
``Kc (1 + 1/(Ti s)) (1 + Td s)``; :meth:`Gains.parallel` turns either into the parallel
``kp + ki/s + kd s`` of the profiles (ideal: ``kp = Kc``, ``ki = Kc/Ti``, ``kd = Kc Td``;
series: ``kp = Kc (1 + Td/Ti)``, ``ki = Kc/Ti``, ``kd = Kc Td``).

- ``simc`` (Skogestad 2003), tuning constant ``tau_c`` (default ``L``: tight and robust):
  FOPDT PI ``Kc = T / (K (tau_c + L))``, ``Ti = min(T, 4 (tau_c + L))``; SOPDT PID (series)
  the same on the first lag with ``Td = T2``; integrating PI ``Kc = 1 / (K (tau_c + L))``,
  ``Ti = 4 (tau_c + L)``.
- ``lambda`` (IMC), closed-loop time constant ``lambda`` (default: the dominant lag ``T``
  or ``T1``, the loop as fast as the process; an integrating process: ``3 L``): FOPDT PI
  ``Kc = T / (K (lambda + L))``, ``Ti = T``; SOPDT PID (ideal) ``Kc = (T1 + T2) / (K
  (lambda + L))``, ``Ti = T1 + T2``, ``Td = T1 T2 / (T1 + T2)``; integrating PI
  ``Kc = (2 lambda + L) / (K (lambda + L)^2)``, ``Ti = 2 lambda + L``.
- ``amigo-pi``, ``amigo-pid`` (Astrom and Hagglund 2004, 2006), FOPDT:
  PI ``K Kc = 0.15 + (0.35 - L T / (L + T)^2) T / L``,
  ``Ti = 0.35 L + 13 L T^2 / (T^2 + 12 L T + 7 L^2)``;
  PID ``K Kc = 0.2 + 0.45 T / L``, ``Ti = L (0.4 L + 0.8 T) / (L + 0.1 T)``,
  ``Td = 0.5 L T / (0.3 L + T)``; integrating PI ``Kc = 0.35 / (K L)``, ``Ti = 13.4 L``,
  PID ``Kc = 0.45 / (K L)``, ``Ti = 8 L``, ``Td = 0.5 L``. A SOPDT model is first reduced
  to a FOPDT one by Skogestad's half rule (``T = T1 + T2/2``, ``L = L + T2/2``).

The rules divide by the dead time: a model with none (``L`` below ``min_delay``) is given
``min_delay``, which :func:`carlatune.identify.predict` sets to half the trial's sample
period (the delay sampling adds to any loop).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

RULES = ("simc", "lambda", "amigo-pi", "amigo-pid")
#: rule families a user may name: a family's members compete on their prediction
FAMILIES: dict[str, tuple[str, ...]] = {"simc": ("simc",), "lambda": ("lambda",),
                                        "amigo": ("amigo-pi", "amigo-pid"),
                                        **{r: (r,) for r in RULES}}


@dataclass(frozen=True)
class Gains:
    rule: str
    Kc: float
    Ti: float          # inf: no integral action
    Td: float
    form: str          # "ideal" or "series"
    #: how the rule was applied (its tuning constant), for reports
    note: str = ""

    def parallel(self) -> dict[str, float]:
        ki = self.Kc / self.Ti if math.isfinite(self.Ti) else 0.0
        kp = self.Kc * (1.0 + self.Td / self.Ti) if self.form == "series" else self.Kc
        return {"kp": kp, "ki": ki, "kd": self.Kc * self.Td}


def _half_rule(p: Mapping[str, float]) -> tuple[float, float]:
    """A SOPDT model's FOPDT approximation ``(T, L)`` (Skogestad's half rule)."""
    return p["T1"] + p["T2"] / 2.0, p["L"] + p["T2"] / 2.0


def simc(kind: str, p: Mapping[str, float], L: float, tau_c: float | None = None) -> Gains:
    tc = L if tau_c is None else tau_c
    note = f"tau_c = {tc:.3g} s"
    if kind == "integrating":
        return Gains("simc", 1.0 / (p["K"] * (tc + L)), 4.0 * (tc + L), 0.0, "ideal", note)
    T = p["T"] if kind == "fopdt" else p["T1"]
    Kc = T / (p["K"] * (tc + L))
    Ti = min(T, 4.0 * (tc + L))
    if kind == "sopdt":
        return Gains("simc", Kc, Ti, p["T2"], "series", note)
    return Gains("simc", Kc, Ti, 0.0, "ideal", note)


def lambda_rule(kind: str, p: Mapping[str, float], L: float, lam: float | None = None
                ) -> Gains:
    if kind == "integrating":
        lm = 3.0 * L if lam is None else lam
        return Gains("lambda", (2 * lm + L) / (p["K"] * (lm + L) ** 2), 2 * lm + L, 0.0,
                     "ideal", f"lambda = {lm:.3g} s")
    if kind == "fopdt":
        lm = p["T"] if lam is None else lam
        return Gains("lambda", p["T"] / (p["K"] * (lm + L)), p["T"], 0.0, "ideal",
                     f"lambda = {lm:.3g} s")
    t1, t2 = p["T1"], p["T2"]
    lm = t1 if lam is None else lam
    return Gains("lambda", (t1 + t2) / (p["K"] * (lm + L)), t1 + t2, t1 * t2 / (t1 + t2),
                 "ideal", f"lambda = {lm:.3g} s")


def _fopdt_of(kind: str, p: Mapping[str, float], L: float) -> tuple[float, float, str]:
    if kind == "sopdt":
        T, L2 = _half_rule({**p, "L": L})
        return T, L2, f"half rule: T = {T:.3g} s, L = {L2:.3g} s"
    return p["T"], L, ""


def amigo_pi(kind: str, p: Mapping[str, float], L: float) -> Gains:
    if kind == "integrating":
        return Gains("amigo-pi", 0.35 / (p["K"] * L), 13.4 * L, 0.0, "ideal")
    T, L, note = _fopdt_of(kind, p, L)
    Kc = (0.15 + (0.35 - L * T / (L + T) ** 2) * T / L) / p["K"]
    Ti = 0.35 * L + 13.0 * L * T ** 2 / (T ** 2 + 12.0 * L * T + 7.0 * L ** 2)
    return Gains("amigo-pi", Kc, Ti, 0.0, "ideal", note)


def amigo_pid(kind: str, p: Mapping[str, float], L: float) -> Gains:
    if kind == "integrating":
        return Gains("amigo-pid", 0.45 / (p["K"] * L), 8.0 * L, 0.5 * L, "ideal")
    T, L, note = _fopdt_of(kind, p, L)
    Kc = (0.2 + 0.45 * T / L) / p["K"]
    Ti = L * (0.4 * L + 0.8 * T) / (L + 0.1 * T)
    Td = 0.5 * L * T / (0.3 * L + T)
    return Gains("amigo-pid", Kc, Ti, Td, "ideal", note)


_RULE: dict[str, Callable[[str, Mapping[str, float], float], Gains]] = {
    "simc": simc, "lambda": lambda_rule, "amigo-pi": amigo_pi, "amigo-pid": amigo_pid}


def apply_rule(rule: str, kind: str, parameters: Mapping[str, float], *,
               min_delay: float = 0.0) -> Gains:
    """``rule``'s gains for the model ``kind`` with ``parameters`` (``K``, ``T`` or ``T1``,
    ``T2``, ``L``)."""
    if rule not in _RULE:
        raise ValueError(f"unknown rule {rule!r}")
    L = max(float(parameters["L"]), min_delay)
    if L <= 0:
        raise ValueError("the rules need a dead time > 0 (give min_delay)")
    gains = _RULE[rule](kind, parameters, L)
    if parameters["L"] < L:
        extra = f"L taken as {L:.3g} s (half a sample period)"
        gains = Gains(gains.rule, gains.Kc, gains.Ti, gains.Td, gains.form,
                      f"{gains.note}; {extra}" if gains.note else extra)
    return gains


def all_rules(kind: str, parameters: Mapping[str, float], *, min_delay: float = 0.0
              ) -> dict[str, Gains]:
    return {r: apply_rule(r, kind, parameters, min_delay=min_delay) for r in RULES}
