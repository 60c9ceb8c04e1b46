"""The machine problems of ``carlatune bench peers``: a dry run's trials outside the tuner.

A machine problem is a built-in profile with a simulated plant; its parameters, all of them
(every agent of a multi-agent profile), are one joint action per trial for every method.
Trials go through the same driver, trial protocol and reward as a dry run. A
recommendation is scored on a copy of the plant in its current state (so scoring it leaves
the run's own plant untouched, which matters for the plants that drift or wear), by the
mean reward of ``VERIFY_TRIALS`` trials held at the recommended values.

Normalization. A scan of the range (the test functions' way) does not carry to three
parameters, so a machine's range is what was measured: ``lo`` is the smallest trial reward
of any method and seed; ``hi`` the best answer known, its median over the seeds: a
method's recommendation at a budget, or the known optimum of
:mod:`carlatune.bench.references` where the machine has one (:data:`REFERENCES`),
scored the same way on each seed's fresh plant (:func:`carlatune.bench.peers.machine_range`).
Not the largest single trial or recommendation: on a noisy machine one lucky score would
set every regret.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from typing import Any

from carlatune.profile import Profile

VERIFY_TRIALS = 3

Reference = Callable[[Profile, Any], dict[str, float]]


def _linear_motor_time(profile: Profile, plant: Any) -> dict[str, float]:
    from carlatune.bench.references import linear_motor_optimal_stroke

    target = profile.reward.terms[0].target
    return {"stroke": linear_motor_optimal_stroke(plant, "time", float(target))}


def _linear_motor_position(profile: Profile, plant: Any) -> dict[str, float]:
    from carlatune.bench.references import linear_motor_optimal_stroke

    return {"stroke": linear_motor_optimal_stroke(plant, "position")}


def _state_feedback(profile: Profile, plant: Any) -> dict[str, float]:
    from carlatune.bench.references import best_linear_gains

    (k1, k2), _cost = best_linear_gains(plant)
    return {"k1": k1, "k2": k2}


def _tractor(profile: Profile, plant: Any) -> dict[str, float]:
    from carlatune.bench.references import tractor_reference

    ref = tractor_reference(plant)
    return {n: ref[n] for n in profile.parameters}


def _wire_winder(profile: Profile, plant: Any) -> dict[str, float]:
    from carlatune.bench.references import wire_winder_optimum

    # the flat-winding turns of the empty bobbin: where every run starts
    return wire_winder_optimum(plant, 0.0)


#: built-in profile -> its known optimum (none for the FOPDT loop, whose rules are rules of
#: thumb, nor for the reservoirs, whose map is a Monte-Carlo estimate)
REFERENCES: dict[str, Reference] = {
    "linear-motor": _linear_motor_time,
    "linear-motor-position": _linear_motor_position,
    "double-integrator": _state_feedback,
    "dc-motor": _state_feedback,
    "tractor": _tractor,
    "tractor-pid": _tractor,
    "wire-winder": _wire_winder,
    "wire-winder-round": _wire_winder,
}


class MachineEvaluator:
    """One machine for one seed: bounds, baseline, and the reward of a candidate.
    ``model``: the ``driver.sim`` section of a process model the profile's loop runs
    against instead of its own plant (``bench peers --model``)."""

    def __init__(self, profile_name: str, seed: int,
                 model: Mapping[str, Any] | None = None) -> None:
        from carlatune.profile import load_profile
        from carlatune.session import DRY_RUN, build_driver

        self.name = profile_name
        self.profile = load_profile(profile_name)
        self.bounds = dict(self.profile.bounds)
        self.baseline: dict[str, float] | None = dict(self.profile.baseline)
        self.driver = build_driver(self.profile, DRY_RUN, seed, model)
        self.driver.open()
        self.holding: dict[str, float] | None = None
        self.measured: list[float] = []

    def _trial(self, driver: Any, cand: Mapping[str, float],
               holding: dict[str, float] | None) -> tuple[float | None, dict[str, float]]:
        """The trial's reward (None: it failed or was aborted) and the values it set."""
        from carlatune.trial import OK, run_trial, written_values

        values = written_values(self.profile, cand)
        result = run_trial(driver, self.profile, values, holding)
        if result.status == OK and result.reward is not None:
            return float(result.reward), values
        return None, values

    def _scored(self, reward: float | None) -> float:
        # a failed trial is scored as the tuner journals it: the profile's reward.failed,
        # or the worst reward measured
        if reward is not None:
            return reward
        if self.profile.reward.failed is not None:
            return float(self.profile.reward.failed)
        return min(self.measured) if self.measured else 0.0

    def observe(self, cand: Mapping[str, float], k: int) -> tuple[float | None, float]:
        r, self.holding = self._trial(self.driver, cand, self.holding)
        scored = self._scored(r)
        if r is not None:
            self.measured.append(r)
        return r, scored

    def score(self, cand: Mapping[str, float]) -> float:
        """Mean reward of the candidate held for a few trials, on a copy of the plant."""
        driver = copy.deepcopy(self.driver)
        holding = self.holding
        total = 0.0
        for _ in range(VERIFY_TRIALS):
            r, holding = self._trial(driver, cand, holding)
            total += self._scored(r)
        return total / VERIFY_TRIALS

    def reference(self) -> dict[str, float] | None:
        """The known optimum for this seed's plant (clipped to the bounds), if there is one."""
        ref = REFERENCES.get(self.name)
        if ref is None:
            return None
        cand = ref(self.profile, self.driver.plant)
        return {n: min(hi, max(lo, float(cand[n]))) for n, (lo, hi) in self.bounds.items()}

    def close(self) -> None:
        self.driver.close()


def reference_score(name: str, seed: int) -> float | None:
    """The score of the machine's known optimum on this seed's fresh plant."""
    ev = MachineEvaluator(name, seed)
    try:
        cand = ev.reference()
        return None if cand is None else ev.score(cand)
    finally:
        ev.close()


__all__ = ["REFERENCES", "VERIFY_TRIALS", "MachineEvaluator", "reference_score"]
