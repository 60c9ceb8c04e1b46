"""What a run recommends: the tuned values, the start values or the baseline values.

One choice, made the same way wherever a run's end is read (the tuner's summary, the
gains file, ``carlatune apply``, ``bench loops``): the verified recommendation when its
verification trial scored better than every other measured trial of fixed values, the
baseline trial and, in a run given ``--start``, the start trial; else the better of those
two. A trial that did not complete (no reward) loses to any that did; between a baseline
and a start that score the same the baseline is kept (the drive's known-good values). A
run without a verification trial recommends the learner's values, never measured, and
says so: nothing measured them to compare.

So a finished run never recommends values that measured worse than its baseline or its
start, as far as one trial of each can tell.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

TUNED, START, BASELINE = "tuned", "start", "baseline"
#: every value of a gains file's ``run.recommends``
RECOMMENDS = (TUNED, START, BASELINE)


@dataclass(frozen=True)
class Choice:
    #: :data:`TUNED`, :data:`START` or :data:`BASELINE`
    recommends: str
    #: why, with the scores: the text of ``run.recommendation`` in brackets
    why: str
    #: the measured reward of the recommended values (None: not measured)
    reward: float | None

    @property
    def text(self) -> str:
        """``run.recommendation``: ``tuned (the verification trial scored ...)``."""
        return f"{self.recommends} ({self.why})"


def score_text(x: float | None) -> str:
    return "no reward (the trial did not complete)" if x is None else f"{x:.6g}"


def choose(tuned: float | None, baseline: float | None, start: float | None, *,
           verified: bool, has_baseline: bool = True, started: bool = False) -> Choice:
    """The recommendation from the measured rewards of the verification (``tuned``),
    baseline and start trials (None: the trial did not complete). ``verified``: the run
    has a verification trial; ``has_baseline``: a baseline trial; ``started``: a start
    trial (whose reward is ``start``)."""
    if not verified:
        return Choice(TUNED, "the learner's recommendation, not verified", None)
    rivals = ([(BASELINE, baseline)] if has_baseline else []) + (
        [(START, start)] if started else [])
    if not rivals:
        return Choice(TUNED, "the verification trial; no baseline trial", tuned)
    why = f"the verification trial scored {score_text(tuned)}" + "".join(
        f", the {name} {score_text(reward)}" for name, reward in rivals)
    measured = [(name, reward) for name, reward in rivals if reward is not None]
    if not measured or (tuned is not None and all(tuned > r for _, r in measured)):
        return Choice(TUNED, why, tuned)
    # max keeps the first of equals: the baseline, listed first
    name, reward = max(measured, key=lambda m: m[1])
    return Choice(name, why, reward)


def recommended_values(recommends: str, tuned: Mapping[str, float],
                       baseline: Mapping[str, float],
                       start: Mapping[str, float] | None) -> dict[str, float]:
    """The values that ``recommends`` names (the tuned ones where it names a start the run
    did not measure)."""
    if recommends == BASELINE:
        return dict(baseline)
    if recommends == START and start is not None:
        return dict(start)
    return dict(tuned)
