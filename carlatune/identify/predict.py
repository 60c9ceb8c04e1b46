"""The rules' gains for a profile: in its parameters, clipped to its bounds, each scored
by simulating the identified model in closed loop through the profile's own trial.

The simulation is a dry run's: the process plant (:mod:`carlatune.drivers.sim.process`)
with the model, under the profile's channel names (:func:`carlatune.process_model.
plant_config`), the plant at rest on the baseline gains, then one trial of the profile
(its settle, excitation, sample rate and envelopes) with the rule's gains, scored with the
profile's reward terms: the reward a learning trial with those gains would be told. The
model's noise is left out, so the prediction is the same every time.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from carlatune.identify.rules import FAMILIES, RULES, Gains, apply_rule
from carlatune.process_model import ProcessModel, channel_roles, plant_config
from carlatune.profile.model import Profile
from carlatune.trial import OK, run_trial, written_values

GAIN_ROLES = ("kp", "ki", "kd")


@dataclass(frozen=True)
class Prediction:
    reward: float | None
    metrics: dict[str, float]
    status: str
    error: str | None = None


@dataclass(frozen=True)
class RuleResult:
    gains: Gains
    #: the rule's parallel gains by role (kp, ki, kd), before clipping
    parallel: dict[str, float]
    #: the profile's parameters: the rule's gains clipped to their bounds, the rest at
    #: their baselines
    candidate: dict[str, float]
    #: parameter -> (the rule's value, the bound it was clipped to)
    clipped: dict[str, tuple[float, float]] = field(default_factory=dict)
    prediction: Prediction | None = None

    @property
    def rule(self) -> str:
        return self.gains.rule


def gain_parameters(profile: Profile, model: ProcessModel) -> dict[str, str]:
    """Role (kp, ki, kd) -> the profile's parameter that writes that gain's channel."""
    roles = channel_roles(model, profile)
    out: dict[str, str] = {}
    for role in GAIN_ROLES:
        channel = roles.get(role, role)
        for p in profile.parameters.values():
            if p.write == channel:
                out[role] = p.name
    return out


def in_form(parallel: Mapping[str, float], form: str) -> dict[str, float] | None:
    """Parallel gains as a drive of ``form`` takes them (None: not realizable there)."""
    p, i, d = parallel["kp"], parallel["ki"], parallel["kd"]
    if form == "parallel":
        return dict(parallel)
    if form == "ideal":
        return {"kp": p, "ki": i / p, "kd": d / p} if p > 0 else None
    # series: kp (1 + ki kd) = p, kp ki = i, kp kd = d
    disc = p * p - 4.0 * i * d
    if disc < 0 or p <= 0:
        return None
    kp = (p + math.sqrt(disc)) / 2.0
    return {"kp": kp, "ki": i / kp, "kd": d / kp}


def candidate_of(profile: Profile, model: ProcessModel, parallel: Mapping[str, float]
                 ) -> tuple[dict[str, float], dict[str, tuple[float, float]]]:
    """The profile's parameters for gains ``parallel`` (in the drive's form, the model's
    ``form`` option), clipped to their bounds; and what was clipped."""
    form = str(model.options.get("form", "parallel"))
    gains = in_form(parallel, form)
    if gains is None:
        raise ValueError(f"not realizable in the {form} form")
    candidate = dict(profile.baseline)
    clipped: dict[str, tuple[float, float]] = {}
    for role, name in gain_parameters(profile, model).items():
        p = profile.parameters[name]
        value = gains[role]
        bound = min(p.high, max(p.low, value))
        if bound != value:
            clipped[name] = (value, bound)
        candidate[name] = bound
    return candidate, clipped


def predict(profile: Profile, model: ProcessModel, candidate: Mapping[str, float]
            ) -> Prediction:
    """The reward of one trial of ``profile`` with ``candidate`` on ``model``, simulated."""
    from carlatune.drivers.sim.driver import SimDriver

    quiet = dataclasses.replace(model, options={**model.options, "noise": 0.0})
    config = plant_config(quiet, profile)
    driver = SimDriver.from_config(config, base_dir=profile.source.parent, seed=0)
    with driver:
        result = run_trial(driver, profile, written_values(profile, candidate),
                           written_values(profile, profile.baseline))
    return Prediction(result.reward, dict(result.metrics), str(result.status), result.error)


def rule_results(profile: Profile, model: ProcessModel, *, rules: tuple[str, ...] = RULES
                 ) -> list[RuleResult]:
    """Every rule's gains for ``model``, as the profile's parameters, with predictions."""
    min_delay = 0.5 / profile.trial.sample_rate
    out: list[RuleResult] = []
    for rule in rules:
        gains = apply_rule(rule, model.kind, model.parameters, min_delay=min_delay)
        parallel = gains.parallel()
        try:
            candidate, clipped = candidate_of(profile, model, parallel)
        except ValueError as err:
            out.append(RuleResult(gains, parallel, dict(profile.baseline),
                                  prediction=Prediction(None, {}, "unrealizable", str(err))))
            continue
        out.append(RuleResult(gains, parallel, candidate, clipped,
                              predict(profile, model, candidate)))
    return out


def best_rule(results: list[RuleResult], family: str | None = None) -> RuleResult:
    """The result of highest predicted reward, among ``family``'s rules when given
    (``amigo``: the better of its PI and PID)."""
    pool = [r for r in results if family is None or r.rule in FAMILIES[family]]
    scored = [r for r in pool if r.prediction is not None and r.prediction.status == OK
              and r.prediction.reward is not None]
    if not scored:
        names = ", ".join(r.rule for r in pool)
        raise ValueError(f"no rule's gains ({names}) complete the profile's trial on the "
                         "model")
    return max(scored, key=lambda r: r.prediction.reward if r.prediction and
               r.prediction.reward is not None else -math.inf)
