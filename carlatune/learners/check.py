"""``check_learner``: whether a learner keeps the protocol of :mod:`carlatune.learners.base`.

As gymnasium's ``check_env`` for an environment: a learner of the registry, or one of a
third party, is driven through a short run of its own asks, told a seeded synthetic reward
(of a large offset and scale, some trials failed), and each promise of the protocol is
checked on the way:

- ``ask`` returns every parameter, as a finite float inside its bounds, and the same
  candidate again until it is told;
- ``tell`` accepts finite rewards and ``tell_failed`` failed trials, and ``tell`` refuses
  a non-finite reward with a :class:`~carlatune.errors.UsageError`, the candidate still
  pending;
- ``state_dict`` is plain JSON (no NaN or infinity), and a learner rebuilt with
  ``from_state`` from it, written with sorted keys and read back (as the checkpoint is),
  asks the same candidates draw for draw, recommends the same, and takes over a pending
  candidate;
- ``recommend`` is inside the bounds, before any trial too; ``convergence`` is in [0, 1];
- none of it does I/O: no file opened (beyond the reading of code an import does), no
  socket, no process.

A broken promise raises :class:`LearnerCheckError` naming the learner, the trial and what
was expected.
"""

from __future__ import annotations

import json
import math
import sys
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import numpy as np

from carlatune.errors import UsageError
from carlatune.learners.base import Bounds, Candidate, Learner

#: every how many trials the checker fails one (``tell_failed``)
FAIL_EVERY = 5
#: the synthetic reward: OFFSET + SCALE * (a smooth hill in the unit box) + noise, far from
#: [0, 1], as real costs are
OFFSET, SCALE = -1.0e4, 1.0e3

_IO_EVENTS = ("socket.connect", "socket.bind", "socket.sendto", "subprocess.Popen",
              "os.system", "os.exec", "os.posix_spawn", "os.spawn", "os.fork",
              "os.remove", "os.rename", "os.mkdir", "shutil.copyfile", "shutil.rmtree")
#: files an import reads: what an open of these is for is the import's, not the learner's
_CODE = (".py", ".pyc", ".so", ".pyd", ".pth", ".dist-info", ".typed")

_guard = threading.local()
_hooked = False


class LearnerCheckError(AssertionError):
    """A learner broke a promise of the ask/tell protocol."""


def _audit(event: str, args: tuple[Any, ...]) -> None:
    watched: list[str] | None = getattr(_guard, "events", None)
    if watched is None:
        return
    if event == "open":
        path, mode = args[0], args[1] if len(args) > 1 else "r"
        writes = isinstance(mode, str) and any(c in mode for c in "wax+")
        code = isinstance(path, str | bytes) and str(path).endswith(_CODE)
        if writes or not code:
            watched.append(f"open({path!r}, {mode!r})")
    elif event.startswith(_IO_EVENTS):
        watched.append(event)


@contextmanager
def _no_io(owner: str, what: str) -> Iterator[None]:
    """Raise LearnerCheckError if the block does I/O (an audit hook, installed once)."""
    global _hooked
    if not _hooked:
        sys.addaudithook(_audit)  # cannot be removed: it watches only inside this block
        _hooked = True
    _guard.events = []
    try:
        yield
    finally:
        seen: list[str] = _guard.events
        _guard.events = None
    if seen:
        raise LearnerCheckError(f"{owner}: {what} did I/O ({', '.join(seen[:3])}); a learner "
                                "does none")


def _fail(owner: str, message: str) -> LearnerCheckError:
    return LearnerCheckError(f"{owner}: {message}")


def _check_candidate(owner: str, what: str, cand: Any, bounds: Bounds) -> Candidate:
    if not isinstance(cand, Mapping):
        raise _fail(owner, f"{what} returned {type(cand).__name__}, not a mapping")
    if set(cand) != set(bounds):
        raise _fail(owner, f"{what} returned the parameters {sorted(cand)}, expected "
                    f"{sorted(bounds)}")
    out: Candidate = {}
    for name, (lo, hi) in bounds.items():
        v = cand[name]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise _fail(owner, f"{what} gave {name} = {v!r}, not a finite float")
        if not lo <= v <= hi:
            raise _fail(owner, f"{what} gave {name} = {v!r}, outside its bounds [{lo}, {hi}]")
        out[name] = float(v)
    return out


def _round_trip(owner: str, learner: Learner) -> Learner:
    """The learner rebuilt from its state written as JSON with sorted keys (as a
    checkpoint is) and read back."""
    state = learner.state_dict()
    try:
        text = json.dumps(state, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as err:
        raise _fail(owner, f"state_dict() is not plain JSON: {err}") from None
    return type(learner).from_state(json.loads(text))


class _Reward:
    """The checker's seeded reward of a candidate: a hill in the unit box, offset, scaled,
    with noise; every FAIL_EVERY-th trial fails instead."""

    def __init__(self, bounds: Bounds, seed: int) -> None:
        self.bounds = dict(bounds)
        self.rng = np.random.default_rng(seed)
        self.centre = self.rng.uniform(0.2, 0.8, len(bounds))

    def __call__(self, cand: Candidate, trial: int) -> float | None:
        noise = float(self.rng.normal(0.0, 0.05))  # drawn either way: one stream
        if trial % FAIL_EVERY == FAIL_EVERY - 1:
            return None
        unit = np.array([(cand[n] - lo) / (hi - lo) if hi > lo else 0.5
                         for n, (lo, hi) in self.bounds.items()])
        return OFFSET + SCALE * (float(np.exp(-4.0 * np.sum((unit - self.centre) ** 2)))
                                 + noise)


def _tell(learner: Learner, cand: Candidate, reward: float | None) -> None:
    if reward is None:
        learner.tell_failed(cand)
    else:
        learner.tell(cand, reward)


def check_learner(learner: Learner | Callable[[], Learner], *, bounds: Bounds | None = None,
                  trials: int = 60, seed: int = 0) -> None:
    """Drive ``learner`` (a fresh one, or a function that makes one) through ``trials``
    trials and raise :class:`LearnerCheckError` at the first broken promise of the
    protocol. ``bounds``: the learner's parameters, if its ``param_bounds()`` does not
    give them. The learner is used up by the check."""
    if not isinstance(learner, Learner):
        learner = learner()
    owner = f"learner {learner.kind or type(learner).__name__!r}"
    box = dict(bounds if bounds is not None else learner.param_bounds())
    if not box:
        raise _fail(owner, "param_bounds() is empty: give check_learner its bounds")
    reward = _Reward(box, seed)
    with _no_io(owner, "recommend() before any trial"):
        _check_candidate(owner, "recommend() before any trial", learner.recommend(), box)
    for k in range(trials):
        where = f"trial {k + 1}"
        with _no_io(owner, f"{where}: ask()"):
            cand = _check_candidate(owner, f"{where}: ask()", learner.ask(), box)
            if learner.ask() != cand:
                raise _fail(owner, f"{where}: a second ask() before the tell gave another "
                            "candidate (ask must repeat the pending one)")
        if k == 1:
            _check_refuses_nan(owner, where, learner, cand)
        if k % 7 == 3:
            # a checkpoint between ask and tell: the rebuilt learner takes the ask over
            clone = _round_trip(owner, learner)
            if clone.ask() != cand:
                raise _fail(owner, f"{where}: rebuilt from state_dict() between ask and "
                            "tell, it asked another candidate than the pending one")
            learner = clone
        r = reward(cand, k)
        with _no_io(owner, f"{where}: {'tell_failed' if r is None else 'tell'}()"):
            try:
                _tell(learner, cand, r)
            except UsageError as err:
                told = "tell_failed(candidate)" if r is None else f"tell(candidate, {r!r})"
                raise _fail(owner, f"{where}: {told} was refused: {err}") from None
            rec = _check_candidate(owner, f"{where}: recommend()", learner.recommend(), box)
            conv = learner.convergence()
        if not (isinstance(conv, int | float) and 0.0 <= conv <= 1.0):
            raise _fail(owner, f"{where}: convergence() = {conv!r}, not in [0, 1]")
        if k % 11 == 5:
            _check_same_draws(owner, where, learner, _round_trip(owner, learner), box,
                              k + 1, rec)


def _check_refuses_nan(owner: str, where: str, learner: Learner, cand: Candidate) -> None:
    for bad in (math.nan, math.inf):
        try:
            learner.tell(cand, bad)
        except UsageError:
            pass
        else:
            raise _fail(owner, f"{where}: tell(candidate, {bad!r}) was accepted (a failed "
                        "trial is told with tell_failed, a bad reward refused with a "
                        "UsageError)")
        if learner.ask() != cand:
            raise _fail(owner, f"{where}: after a refused tell, ask() gave another candidate "
                        "(the refused tell must leave the ask pending)")


def _check_same_draws(owner: str, where: str, learner: Learner, clone: Learner,
                      box: Bounds, start: int, rec: Candidate) -> None:
    """``learner`` and its ``clone`` (from its state) told the same few trials (a reward
    stream of their own): the same draws and recommendations."""
    if clone.recommend() != rec:
        raise _fail(owner, f"{where}: rebuilt from state_dict(), it recommends "
                    f"{clone.recommend()} instead of {rec}")
    side = _Reward(box, start)
    for j in range(start, start + 2 * FAIL_EVERY):
        a, b = learner.ask(), clone.ask()
        if a != b:
            raise _fail(owner, f"{where}: rebuilt from state_dict() (JSON, sorted keys), "
                        f"its draw {j - start + 1} was {b} instead of {a}")
        r = side(a, j)
        _tell(learner, a, r)
        _tell(clone, b, r)
        if learner.recommend() != clone.recommend():
            raise _fail(owner, f"{where}: rebuilt from state_dict(), its recommendation "
                        f"after draw {j - start + 1} differs from the original's")


__all__ = ["FAIL_EVERY", "LearnerCheckError", "check_learner"]
