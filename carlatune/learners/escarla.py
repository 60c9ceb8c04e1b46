"""ESCARLA (thesis 5.5, Alg 5.4-5.6): independent CARLAs that explore phase after phase.

Each phase, every agent (one per parameter) learns as a CARLA on its own virtual unit
interval while tracking the absolute covariance between its actions and the shared reward
over the last ``cov_window`` trials. The covariance peaks as the team enters a basin of
attraction; at that moment the percentile interval of eq 5.41 (confidence ``confidence``)
of the agent's policy marks the basin. When every agent's convergence reaches ``conv_stp``
the phase ends: its converged joint action and average reward are kept, each agent cuts its
interval out of its range (Fig 5.4, :class:`~carlatune.learners.exclusion.ExclusionMap`)
and learning restarts. After ``max_phases`` phases the best phase's joint action is
recommended and asked from then on (Alg 5.4, "select best strategy").

With the thesis's learning rate of 0.1 (its Fig 5.3 used 0.005) the covariance can peak
during the first, nearly uniform sweep, whose percentile interval is almost the whole range;
maxima therefore count only once the agent's convergence reaches ``cov_after`` (0.5 by
default, 0 for the thesis's rule as printed).

The interval is not computed at every new covariance maximum: the mixture is append-only,
so the policy as it was at that trial is a prefix of the current one, and only its length
is recorded; the percentiles are taken once, at the end of the phase, or earlier if the
prefix is about to be folded away or to fade below double precision (a long phase).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from carlatune.learners.automaton import CARLA_OPTIONS, Automaton, Window
from carlatune.learners.base import Bounds, Candidate
from carlatune.learners.box import BoxLearner
from carlatune.learners.carla import FLAT_PEAK
from carlatune.learners.exclusion import ExclusionMap
from carlatune.learners.options import Option, count, one_of, optional, unit_open
from carlatune.learners.pending import check_reward, check_told

ESCARLA_OPTIONS: dict[str, Option] = {
    **CARLA_OPTIONS,
    "conv_stp": Option(0.95, unit_open, "a float in (0, 1)",
                       "convergence every agent must reach to end a phase"),
    "confidence": Option(0.9, unit_open, "a float in (0, 1)",
                         "c of eq 5.41: the excluded interval holds this much probability"),
    "cov_window": Option(100, count(4), "an integer >= 4",
                         "trials over which the action-reward covariance is measured"),
    "cov_after": Option(0.5, lambda v: isinstance(v, int | float) and 0 <= v < 1,
                        "a float in [0, 1)",
                        "agent convergence from which covariance maxima are recorded"),
    "max_phases": Option(4, count(1), "an integer >= 1",
                         "exploration phases before the best one is selected"),
    "max_phase_trials": Option(None, optional(count(10)), "null or an integer >= 10",
                               "end a phase after this many trials even if not converged "
                               "(null: budget / (max_phases + 1) when the loop gives a "
                               "budget, else never)"),
    "interval_rule": Option("peak", one_of("peak", "moved"), "'peak' or 'moved'",
                            "eq 5.41 interval: the policy's at the covariance maximum (Alg "
                            "5.5), or that interval moved to hold the phase's converged "
                            "action when it does not"),
    "keep": Option(0.02, unit_open, "a float in (0, 1)",
                   "smallest fraction of a range left after exclusions"),
}


class CovWindow:
    """|cov(action, reward)| over the last ``size`` trials, O(1) per push."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.pairs: list[tuple[float, float]] = []
        self.ref = 0.0
        self.sa = self.sr = self.sar = 0.0
        self.pushes = 0

    def push(self, a: float, r: float) -> None:
        if self.pushes == 0:
            self.ref = r
        self.pairs.append((a, r))
        d = r - self.ref
        self.sa += a
        self.sr += d
        self.sar += a * d
        if len(self.pairs) > self.size:
            oa, orw = self.pairs.pop(0)
            od = orw - self.ref
            self.sa -= oa
            self.sr -= od
            self.sar -= oa * od
        self.pushes += 1
        if self.pushes % self.size == 0:  # recompute so rounding cannot drift
            self.ref = self.pairs[-1][1]
            self.sa = math.fsum(p[0] for p in self.pairs)
            self.sr = math.fsum(p[1] - self.ref for p in self.pairs)
            self.sar = math.fsum(p[0] * (p[1] - self.ref) for p in self.pairs)

    def full(self) -> bool:
        return len(self.pairs) >= self.size

    def value(self) -> float:
        n = len(self.pairs)
        return abs(self.sar / n - (self.sa / n) * (self.sr / n))

    def state_dict(self) -> dict[str, Any]:
        return {"size": self.size, "pairs": [list(p) for p in self.pairs], "ref": self.ref,
                "sa": self.sa, "sr": self.sr, "sar": self.sar, "pushes": self.pushes}

    @classmethod
    def from_state(cls, s: Mapping[str, Any]) -> CovWindow:
        w = cls(int(s["size"]))
        w.pairs = [(float(a), float(r)) for a, r in s["pairs"]]
        w.ref, w.sa, w.sr, w.sar = float(s["ref"]), float(s["sa"]), float(s["sr"]), \
            float(s["sar"])
        w.pushes = int(s["pushes"])
        return w


class Agent:
    """One ESCARLA agent: a CARLA on a virtual interval, its exclusion map, its covariance."""

    def __init__(self, options: Mapping[str, Any]) -> None:
        self.opt = options
        self.carla = Automaton(options)
        self.map = ExclusionMap()
        self.cov = CovWindow(options["cov_window"])
        self.max_cov = -1.0
        self.mark: int | None = None                     # mixture prefix at the maximum
        self.interval: tuple[float, float] | None = None  # computed early if need be

    def restart(self) -> None:
        self.carla = Automaton(self.opt)
        self.cov = CovWindow(self.opt["cov_window"])
        self.max_cov, self.mark, self.interval = -1.0, None, None

    def percentiles(self, upto: int | None) -> tuple[float, float]:
        tail = (1.0 - self.opt["confidence"]) / 2.0  # eq 5.41
        return self.carla.mix.quantile(tail, upto), self.carla.mix.quantile(1.0 - tail, upto)

    def update(self, v: float, reward: float) -> None:
        mix = self.carla.mix
        if self.mark is not None and mix.prefix_fading(self.mark):
            # the memory cap or the precision of doubles is about to lose the marked
            # policy: take it now
            self.interval = self.percentiles(self.mark)
            self.mark = None
        self.carla.update(v, reward)
        self.cov.push(v, reward)
        if self.cov.full() and self.carla.convergence() >= self.opt["cov_after"]:
            c = self.cov.value()
            if c > self.max_cov:
                self.max_cov = c
                self.mark = mix.added
                self.interval = None

    def peak_interval(self) -> tuple[float, float]:
        if self.mark is not None:
            return self.percentiles(self.mark)
        if self.interval is not None:
            return self.interval
        return self.percentiles(None)

    def marked_interval(self) -> tuple[float, float]:
        """The phase's eq 5.41 interval (virtual units) under the ``interval_rule``.

        The covariance can peak while the team passes through another basin than the one
        it converges to: the interval then marks the wrong place and the next phase finds
        the same equilibrium again (on the reservoirs, 21 of 40 first phases ended more
        than a tenth of the range outside it in a parameter). 'moved' keeps the peak's
        width, the basin's size as the thesis estimates it, and centres it on the
        converged action, slid back inside [0, 1] if need be.
        """
        lo, hi = self.peak_interval()
        if self.opt["interval_rule"] == "peak":
            return lo, hi
        mode = self.carla.mix.mode()
        if lo <= mode <= hi:
            return lo, hi
        width = hi - lo
        lo = min(max(mode - width / 2.0, 0.0), 1.0 - width)
        return lo, lo + width

    def state_dict(self) -> dict[str, Any]:
        return {"carla": self.carla.state_dict(), "map": self.map.state_dict(),
                "cov": self.cov.state_dict(), "max_cov": self.max_cov, "mark": self.mark,
                "interval": None if self.interval is None else list(self.interval)}

    @classmethod
    def from_state(cls, options: Mapping[str, Any], s: Mapping[str, Any]) -> Agent:
        a = cls(options)
        a.carla = Automaton.from_state(options, s["carla"])
        a.map = ExclusionMap.from_state(s["map"])
        a.cov = CovWindow.from_state(s["cov"])
        a.max_cov = float(s["max_cov"])
        a.mark = None if s["mark"] is None else int(s["mark"])
        a.interval = None if s["interval"] is None else (s["interval"][0], s["interval"][1])
        return a


class ESCARLA(BoxLearner):
    """Exploring selfish CARLA: one agent per parameter, phases of exploration, best kept."""

    kind: ClassVar[str] = "escarla"
    OPTIONS: ClassVar[dict[str, Option]] = ESCARLA_OPTIONS
    uses_hints: ClassVar[bool] = True

    def __init__(self, bounds: Bounds, *, seed: int | None = None,
                 hints: Mapping[str, Any] | None = None, **options: Any) -> None:
        super().__init__(bounds, seed=seed, **options)
        budget = hints.get("trials") if hints else None
        if self.options["max_phase_trials"] is None and isinstance(budget, int) and budget > 0:
            # phases rarely reach conv_stp in a run's budget: end each after an equal share,
            # keeping one share to exploit the best phase (as the games bench does)
            self.options["max_phase_trials"] = max(10, budget // (self.options["max_phases"]
                                                                  + 1))
        self.agents = [Agent(self.options) for _ in self.space.names]
        self.phase_trials = 0
        self.phase_rewards = Window(self.options["cov_window"])
        self.history: list[dict[str, Any]] = []
        self.best: int | None = None
        self.best_trial: tuple[Candidate, float] | None = None
        self.phase_best: tuple[Candidate, float] | None = None  # this phase's best trial

    @property
    def finished(self) -> bool:
        return len(self.history) >= self.options["max_phases"]

    # -- protocol --------------------------------------------------------------------------

    def ask(self) -> Candidate:
        if self.pending is None:
            if self.finished:
                self.pending = self.recommend()
                self.pending_unit = None
            else:
                virtual = [a.carla.sample(self.rng) for a in self.agents]
                self.pending_unit = virtual
                self.pending = {n: self.space.from_unit(i, a.map.forward(v))
                                for i, (n, a, v) in enumerate(zip(self.space.names,
                                                                  self.agents, virtual,
                                                                  strict=True))}
        return dict(self.pending)

    def tell(self, candidate: Mapping[str, float], reward: float) -> None:
        value = check_reward(self.kind, reward)
        check_told(self.kind, self.pending, candidate)
        self.pending = None
        self.trials += 1
        if self.pending_unit is None:  # exploiting the selected phase
            return
        told = {k: float(v) for k, v in candidate.items()}
        if self.best_trial is None or value > self.best_trial[1]:
            self.best_trial = (told, value)
        if self.phase_best is None or value > self.phase_best[1]:
            self.phase_best = (told, value)
        for agent, v in zip(self.agents, self.pending_unit, strict=True):
            agent.update(v, value)
        self.pending_unit = None
        self.phase_trials += 1
        self.phase_rewards.push(value)
        limit = self.options["max_phase_trials"]
        converged = (self.phase_trials >= self.options["cov_window"]
                     and self.phase_convergence() >= self.options["conv_stp"])
        if converged or (limit is not None and self.phase_trials >= limit):
            self._end_phase(converged)

    def _end_phase(self, converged: bool) -> None:
        names = self.space.names
        action: dict[str, float] = {}
        interval: dict[str, list[float]] = {}
        excluded: dict[str, list[float] | None] = {}
        cuts: list[tuple[float, float]] = []
        for i, (name, agent) in enumerate(zip(names, self.agents, strict=True)):
            action[name] = self.space.from_unit(i, agent.map.forward(agent.carla.mix.mode()))
            lo_v, hi_v = agent.marked_interval()
            lo_x, hi_x = agent.map.forward(lo_v), agent.map.forward(hi_v)
            interval[name] = [self.space.from_unit(i, lo_x), self.space.from_unit(i, hi_x)]
            excluded[name] = None
            cuts.append((lo_x, hi_x))
        if self.phase_best is not None and \
                all(a.carla.mix.peak() < FLAT_PEAK for a in self.agents):
            # a phase too short to shape its policies: its mode would be a bound
            action = dict(self.phase_best[0])
        self.phase_best = None
        record = {"phase": len(self.history) + 1, "trials": self.phase_trials,
                  "converged": converged, "action": action,
                  "average_reward": self.phase_rewards.mean(), "interval": interval,
                  "excluded": excluded}
        self.history.append(record)
        if self.best is None or record["average_reward"] > \
                self.history[self.best]["average_reward"]:
            self.best = len(self.history) - 1
        if not self.finished:
            for name, agent, (lo_x, hi_x) in zip(names, self.agents, cuts, strict=True):
                # refused when too little would remain to explore: the range stays as is
                if agent.map.exclude(lo_x, hi_x, keep=self.options["keep"]):
                    excluded[name] = interval[name]
                agent.restart()
        self.phase_trials = 0
        self.phase_rewards = Window(self.options["cov_window"])

    def recommend(self) -> Candidate:
        """The best phase's converged joint action; before any phase ends, the current
        modes, or the best trial so far while every policy is nearly flat."""
        if self.best is not None:
            return dict(self.history[self.best]["action"])
        if self.best_trial is not None and \
                all(a.carla.mix.peak() < FLAT_PEAK for a in self.agents):
            return dict(self.best_trial[0])
        return {n: self.space.from_unit(i, a.map.forward(a.carla.mix.mode()))
                for i, (n, a) in enumerate(zip(self.space.names, self.agents, strict=True))}

    def param_bounds(self) -> dict[str, tuple[float, float]]:
        return self.space.bounds()

    def density(self, name: str, x: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """The current phase's policy density of ``name`` at engineering values ``x``: the
        agent's virtual density carried through its exclusion map (0 on excluded parts)."""
        i = self.space.index(name)
        agent = self.agents[i]
        unit = (np.asarray(x, dtype=float) - self.space.lows[i]) / self.space.span(i)
        flat = np.atleast_1d(unit)
        inside = np.array([any(a <= u <= b for a, b in agent.map.pieces) for u in flat])
        virtual = np.array([agent.map.inverse(float(u)) for u in flat])
        dens = agent.carla.mix.pdf(virtual) / agent.map.remaining  # dv/dx on every piece
        out = np.where(inside, dens, 0.0) / self.space.span(i)
        return np.asarray(out.reshape(np.shape(unit)), dtype=float)

    def phase_convergence(self) -> float:
        """The thesis's measure in the current phase: the least converged agent's conv_k."""
        return min(a.carla.convergence() for a in self.agents)

    def convergence(self) -> float:
        """Progress over the whole run: (phases done + this phase's convergence) / phases.

        It reaches 1 only when the last phase has ended, so a loop stopping at conv_stp
        does not stop ESCARLA after its first phase.
        """
        if self.finished:
            return 1.0
        done = len(self.history)
        return min(1.0, (done + self.phase_convergence()) / self.options["max_phases"])

    def phases(self) -> list[dict[str, Any]]:
        """Per phase, JSON-ready: trials, whether it converged (or hit max_phase_trials), the
        converged joint action, the average reward over its last cov_window trials, the
        eq 5.41 interval per parameter and the part actually excluded (None where the cut
        was refused or after the last phase), in engineering units."""
        out = []
        for i, rec in enumerate(self.history):
            item = dict(rec)
            item["action"] = dict(rec["action"])
            item["interval"] = {k: list(v) for k, v in rec["interval"].items()}
            item["excluded"] = {k: None if v is None else list(v)
                                for k, v in rec["excluded"].items()}
            item["best"] = i == self.best
            out.append(item)
        return out

    # -- state -----------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return self.common_state(
            agents=[a.state_dict() for a in self.agents], phase_trials=self.phase_trials,
            phase_rewards=self.phase_rewards.state_dict(), history=self.phases(),
            best=self.best,
            best_trial=None if self.best_trial is None else list(self.best_trial),
            phase_best=None if self.phase_best is None else list(self.phase_best))

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> ESCARLA:
        learner = cls.restore_common(state)
        learner.agents = [Agent.from_state(learner.options, a) for a in state["agents"]]
        learner.phase_trials = int(state["phase_trials"])
        learner.phase_rewards = Window.from_state(state["phase_rewards"])
        learner.history = [
            {**{k: v for k, v in rec.items() if k != "best"},
             **{k: learner.in_order(rec[k]) for k in ("action", "interval", "excluded")}}
            for rec in state["history"]]
        learner.best = None if state["best"] is None else int(state["best"])
        for key in ("best_trial", "phase_best"):
            bt = state[key]
            setattr(learner, key, None if bt is None else (
                {k: float(v) for k, v in learner.in_order(bt[0]).items()}, float(bt[1])))
        return learner
