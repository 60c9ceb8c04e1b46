"""The tuning loop: baseline trial, start trial, learning trials, a verification trial,
restore.

A run given a start (``--start``, meta.json's ``start``) measures the start values in a
trial of their own right after the baseline (journal kind ``start``, trial 0). Its failure
or abort does not end the run (the start is a suggestion, not the machine's known-good
state: the log and the summary say so), but for ``safety.on_abort: stop``, which stops on
any aborted trial. The learner is not told it: it hears of its own asks only, so that a
resume's replay of the journal is ask/tell pairs. The run's recommendation compares the
verification trial with the baseline and the start (:mod:`carlatune.recommendation`).

As optuna's study loop, a failed trial (a driver timeout, a NaN reading, a reward that
cannot be computed) does not end the run: it is journaled as failed with its parameters,
the learner is told that it failed (``tell_failed``: no reward is invented for it; the
journal's ``reward`` of the trial is the profile's ``reward.failed``, or the worst reward
measured, for the record and the report's plot only), and the loop goes on. Only a safety stop,
repeated failures, the trial budget or the user end a run. Before the first write every
channel the run writes is read from the machine (and journaled); on every way out those
values are written back (:mod:`carlatune.restore`), shielded from further signals
(:mod:`carlatune.signals`) and tried again while the machine does not answer, for the
profile's ``safety.restore_window``. Where the profile names a spare channel
(``safety.owner``), the run writes its token there once those values are read and checks
it before each trial (:mod:`carlatune.owner`).

Resume is exact: the learner is rebuilt from its checkpoint, any journaled trial the
checkpoint had not yet seen is re-told (checking that the learner proposes the very same
candidate), and a simulated plant is brought to the same state by replaying the journaled
writes, so the continued run is the run that would have happened without the crash.
"""

from __future__ import annotations

import datetime as _dt
import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from carlatune.drivers.base import Clock, Driver, WallClock
from carlatune.errors import CarlatuneError, DriverError, SafetyStop, UsageError
from carlatune.journal import (
    BASELINE,
    LEARN,
    START,
    VERIFY,
    BeforeRecord,
    Kind,
    Record,
    RestoreRecord,
    TrialRecord,
    append,
    append_record,
    read_run_journal,
)
from carlatune.learners.base import Learner
from carlatune.owner import Owner
from carlatune.profile.model import Profile
from carlatune.recommendation import Choice, choose, recommended_values
from carlatune.restore import Before, capture, put_back, put_back_text
from carlatune.rundir import RunDir
from carlatune.signals import Interrupted, shielded
from carlatune.trial import ABORTED, FAILED, OK, TrialResult, run_trial, written_values

log = logging.getLogger("carlatune.tuner")

#: the kinds of journal line are carlatune.journal's records, which checks their order
TRIALS = (BASELINE, START, LEARN, VERIFY)
#: the wait after the n-th failure in a row, of a restore attempt or of a trial on the link
#: to the machine: BACKOFF seconds, doubling up to BACKOFF_MAX (0.5, 1, 2, 4, 5, 5, ... s);
#: an outage of a few seconds (a restarted server, a re-plugged cable) is waited out with
#: a few tries, not spent in a burst of them
BACKOFF = 0.5
BACKOFF_MAX = 5.0
#: the checkpoint is a cache of the journal (resume re-tells the trials it had not seen),
#: so it is rewritten at most this often (wall-clock seconds) and on every way out: on a
#: machine every trial, on a simulated plant not a few hundred times a second
CHECKPOINT_EVERY = 1.0
#: learning trials with a policy line each before the lines thin out (:func:`policy_due`)
POLICY_DENSE = 300


@dataclass
class Summary:
    run_dir: str
    trials: int
    best: dict[str, float]
    best_reward: float | None
    baseline_reward: float | None
    failed: int
    stopped_by: str
    #: every written channel was put back (and read back where the medium can)
    restored: bool
    #: channels put back but not read back (the medium cannot tell what they hold)
    unverified: list[str] = field(default_factory=list)
    #: channels a failed restore did not confirm put back (to check on the machine)
    not_put_back: list[str] = field(default_factory=list)
    #: a failed restore's account: where, within which window, why
    restore_failure: str | None = None
    #: best_reward is the verification trial's (else the best learning trial's)
    verified: bool = False
    #: the values of the baseline trial and of the start trial (None: no start trial)
    baseline: dict[str, float] = field(default_factory=dict)
    start: dict[str, float] | None = None
    #: the start trial's reward (None: it did not complete, or there was none), status
    #: (None: no start trial) and error
    start_reward: float | None = None
    start_status: str | None = None
    start_error: str | None = None

    @property
    def choice(self) -> Choice:
        """What the run recommends (:func:`carlatune.recommendation.choose`, as the gains
        file does)."""
        return choose(self.best_reward, self.baseline_reward, self.start_reward,
                      verified=self.verified, started=self.start_status is not None)

    @property
    def recommends(self) -> str:
        return self.choice.recommends

    @property
    def recommended(self) -> dict[str, float]:
        """The values the run recommends: the tuned, start or baseline values."""
        return recommended_values(self.recommends, self.best, self.baseline, self.start)

    def as_dict(self) -> dict[str, Any]:
        choice = self.choice
        return {"run_dir": self.run_dir, "trials": self.trials, "best": self.best,
                "best_reward": self.best_reward, "baseline_reward": self.baseline_reward,
                "start_reward": self.start_reward, "start_status": self.start_status,
                "failed": self.failed, "stopped_by": self.stopped_by,
                "restored": self.restored, "unverified": self.unverified,
                "not_put_back": self.not_put_back, "verified": self.verified,
                "recommends": choice.recommends, "recommendation": choice.text,
                "recommended": self.recommended}


ProgressFn = Callable[[TrialRecord, "Tuner"], None]


def policy_due(trial: int, budget: int) -> bool:
    """Whether learning trial ``trial`` gets a policy line: every one of the first
    POLICY_DENSE, then every second, third, ... trial in each further block of as many, and
    the last. A policy line evaluates the learner's density, whose cost grows with the trials
    told, so a line per trial made long runs quadratic; a plot over the trials loses
    nothing it can show."""
    block, place = divmod(trial - 1, POLICY_DENSE)
    return trial == budget or place % (block + 1) == 0


def backoff(n: int) -> float:
    """The wait after the ``n``-th failure in a row (``n`` >= 1)."""
    return min(BACKOFF * 2.0 ** min(n - 1, 16), BACKOFF_MAX)


def _seconds(x: float) -> str:
    return f"{x:.1f}".rstrip("0").rstrip(".") if x < 10 else f"{x:.0f}"


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


class Tuner:
    def __init__(self, profile: Profile, driver: Driver, learner: Learner, run: RunDir, *,
                 trials: int, progress: ProgressFn | None = None,
                 start: Mapping[str, float] | None = None) -> None:
        self.profile = profile
        #: the start values (``--start``, meta.json's ``start``), measured after the
        #: baseline (None: no start)
        self.start = dict(start) if start is not None else None
        self.driver = driver
        self.learner = learner
        self.run = run
        self.trials = trials
        self.progress = progress
        self.records: list[TrialRecord] = []
        #: learning trials among the records, kept as they are added: the loop asks for it
        #: several times a trial, and counting the records each time made long runs
        #: quadratic
        self.learned = 0
        self.best_seen: float | None = None
        self._restore_error: str | None = None
        self._unverified: list[str] = []
        #: channels the last restore attempt did not confirm put back
        self._not_put_back: list[str] = []
        self._restore_attempts = 0
        #: the last trial failed on the link to the machine (an outage, which may pass)
        self._link_failed = False
        #: the last trial's drop of its start edge did not reach the machine
        self._start_high = False
        #: what the machine held before the first write, put back on every way out (None:
        #: not read yet, so nothing was written either)
        self.before: Before | None = None
        #: the values the machine holds now for the ramped channels (None: unknown)
        self.holding: dict[str, float] | None = None
        #: the wall clock the checkpoints are spaced by (injectable, as the driver's clock)
        self.wall: Callable[[], float] = time.monotonic
        #: the clock outages are waited out on (the restore window, the waits between its
        #: attempts and after a trial that failed on the link): the wall clock on a machine,
        #: whatever the driver's time scale, since an outage passes in real time; a
        #: simulated plant's virtual clock, whose waits take no real time (a plant has no
        #: outages: a restore failing there, a plant that does not keep its values, is
        #: over in a few instant tries). Injectable, as ``wall``.
        self.outage_clock: Clock = driver.clock if driver.kind == "sim" else WallClock()
        self._checkpoint_told: int | None = None
        self._checkpoint_at = -math.inf
        #: the ownership token (safety.owner), claimed once the machine's values are known
        self.owner: Owner | None = (Owner(driver, profile.safety.owner)
                                    if profile.safety.owner is not None else None)

    # -- bookkeeping -------------------------------------------------------------------------
    def learn_records(self) -> list[TrialRecord]:
        return [r for r in self.records if r.kind == LEARN]

    def _record(self, kind: Kind, number: int, candidate: dict[str, float],
                written: dict[str, float], result: TrialResult, told: float | None,
                started: str) -> TrialRecord:
        rec = TrialRecord(index=len(self.records), kind=kind, trial=number,
                          candidate=candidate, written=written, status=result.status,
                          measured_reward=result.reward, reward=told,
                          metrics=result.metrics, error=result.error,
                          duration=result.duration, started=started, ended=_now())
        self.run.save_signals(len(self.records), result.signals)
        append_record(self.run.journal_path, rec)
        self.records.append(rec)
        if kind == LEARN:
            self.learned += 1
        return rec

    def penalty(self) -> float:
        if self.profile.reward.failed is not None:
            return self.profile.reward.failed
        measured = [r.measured_reward for r in self.records
                    if r.measured_reward is not None]
        return min(measured) if measured else 0.0

    def _tell(self, candidate: dict[str, float], status: str, reward: float | None) -> None:
        """The learner told a learning trial's outcome, the same way in the loop and in a
        resume's replay of the journal: its measured reward, or that it failed."""
        if status == OK and reward is not None:
            self.learner.tell(candidate, float(reward))
        else:
            self.learner.tell_failed(candidate)

    def _checkpoint_due(self, *, force: bool = False) -> None:
        told = self.learned
        if told == self._checkpoint_told:
            return
        if force or self.wall() - self._checkpoint_at >= CHECKPOINT_EVERY:
            self.checkpoint()
            self._checkpoint_told, self._checkpoint_at = told, self.wall()

    def checkpoint(self) -> None:
        # the recommendation rides along so that export needs no learner to read a run
        self.run.write_json("checkpoint.json", {"told": self.learned,
                                                "learner": self.learner.state_dict(),
                                                "kind": self.learner.kind,
                                                "recommended": self.learner.recommend(),
                                                "convergence": self.learner.convergence()})

    # -- resume --------------------------------------------------------------------------------
    def load_previous(self) -> None:
        """Read the journal and bring learner (and a simulated plant) up to date."""
        everything = read_run_journal(self.run.journal_path, repair=True,
                                      started=self.start is not None)
        self.records = [r for r in everything if isinstance(r, TrialRecord)]
        self.learned = len(self.learn_records())
        before = [r for r in everything if isinstance(r, BeforeRecord)]
        if before:
            self.before = Before(dict(before[0].values), before[0].read)
        elif self.records:
            # the first line of every journal with trials in it: without it nothing says
            # what to put back
            raise UsageError(f"{self.run.journal_path}: trials but no line of what the "
                             "machine held before the run (kind: before): it cannot be "
                             "resumed")
        told = self._restore_learner()
        for rec in self.learn_records()[told:]:
            cand = self.learner.ask()
            if cand != rec.candidate:
                raise UsageError(f"{self.run.path}: journal trial {rec.trial} does not "
                                 "match the learner's checkpoint (was the run edited?)")
            self._tell(cand, rec.status, rec.measured_reward)
        if self.driver.kind == "sim":
            self._replay(everything)
        moved = [r for r in everything if not isinstance(r, BeforeRecord)]
        if moved:
            self.holding = dict(moved[-1].written)
        elif self.before is not None:
            self.holding = dict(self.before.values)
        measured = [r.measured_reward for r in self.learn_records()
                    if r.measured_reward is not None]
        self.best_seen = max(measured) if measured else None

    def _restore_learner(self) -> int:
        """The learner from its checkpoint; the number of learning trials it was told. The
        checkpoint is a cache of the journal: one that is unreadable, of another version or
        of another learner is left aside and every journaled trial told again. One told of
        more trials than the journal holds (written after their lines, which are fsynced
        first) means the journal lost its last lines: an error, not a run carried on."""
        try:
            ckpt = self.run.read_json("checkpoint.json")
            if ckpt is None:
                return 0
            learner = type(self.learner).from_state(ckpt["learner"])
            told = int(ckpt["told"])
        except (CarlatuneError, KeyError, TypeError, ValueError) as err:
            log.warning("%s: checkpoint not used (%s); the learner is rebuilt from the "
                        "journal", self.run.path, err)
            return 0
        if told > self.learned:
            raise UsageError(f"{self.run.journal_path}: {self.learned} learning trials, but "
                             f"checkpoint.json was written after {told}: lines were deleted "
                             "from the journal's end; the journal is the run's record and "
                             "is not carried on without them")
        self.learner = learner
        return told

    def _replay(self, everything: list[Record]) -> None:
        """A simulated plant continues from the state the journaled trials left it in."""
        previous: dict[str, float] | None = None
        for rec in everything:
            if isinstance(rec, BeforeRecord):
                previous = dict(rec.values)
                continue
            if isinstance(rec, RestoreRecord):
                self.driver.write(rec.written)
                previous = rec.written
                continue
            result = run_trial(self.driver, self.profile, rec.written, previous)
            previous = rec.written
            if result.reward != rec.measured_reward:
                log.warning("replay of trial %s gave reward %s, journal says %s: the plant "
                            "is not deterministic for this seed", rec.index, result.reward,
                            rec.measured_reward)

    # -- the loop ------------------------------------------------------------------------------
    def _one(self, kind: Kind, number: int, candidate: dict[str, float]) -> TrialRecord:
        started = _now()
        written = written_values(self.profile, candidate)
        # self.holding follows the ramp as it goes: a trial cut short by a signal leaves
        # the restore knowing where the machine is, on a medium that cannot be read too
        result = run_trial(self.driver, self.profile, written, self.holding,
                           track=self.holding,
                           check=self.owner.check if self.owner is not None else None,
                           start_high=self._start_high)
        self._link_failed = result.link_failed
        self._start_high = result.start_high
        # where the machine is: the trial's set, the set put back after one that failed
        # part-way, or what it reads back (else the last known, the best guess for a ramp)
        self.holding = result.holding if result.holding is not None else (
            self._held() or self.holding)
        told = result.reward if result.status == OK else self.penalty()
        rec = self._record(kind, number, candidate, written, result, told, started)
        if kind == LEARN:
            self._tell(candidate, result.status, result.reward)
            self._checkpoint_due()
            # the policy after the trial, for reports (thesis Fig 6.9); journaled apart
            # from the trial line so that a trial is never held up by its statistics
            if policy_due(number, self.trials):
                append(self.run.path / "policy.jsonl",
                       {"index": rec.index, "trial": number,
                        "convergence": self.learner.convergence(),
                        "policy": self.learner.policy()}, durable=False)
            if result.reward is not None:
                self.best_seen = (result.reward if self.best_seen is None
                                  else max(self.best_seen, result.reward))
        if result.status != OK:
            log.warning("trial %s %s: %s", number, result.status, result.error)
        if self.progress is not None:
            self.progress(rec, self)
        return rec

    def _held(self) -> dict[str, float] | None:
        """What the machine holds for the ramped channels, read back where a set failed
        part-way and putting the previous set back failed too (None: unknown)."""
        channels = list(written_values(self.profile, self.profile.baseline))
        try:
            if all(self.driver.reads_back(c) for c in channels):
                return self.driver.read_back(channels)
        except (CarlatuneError, OSError) as err:
            log.warning("could not read back where the machine is: %s", err)
        return None

    def _capture_before(self) -> None:
        """Read and journal every channel's value before the first write. If it fails,
        nothing has been written and ``before`` is unset, so the way out puts nothing back;
        from the moment it is set, every way out puts it back."""
        try:
            self.before = capture(self.driver, self.profile)
        except DriverError as err:
            raise type(err)(f"before the first write, reading what the machine holds "
                            f"failed: {err}; nothing was written") from err
        append_record(self.run.journal_path,
                      BeforeRecord(dict(self.before.values), self.before.read, _now()))
        self.holding = dict(self.before.values)

    def _claim(self) -> None:
        """Write this run's ownership token (a new one on every start and resume: what a
        run before it left there is no claim of this one's)."""
        if self.owner is None:
            return
        assert self.before is not None
        token = self.owner.claim(self.before.values[self.owner.channel])
        log.info("ownership token %s written to %s", token, self.owner.channel)

    def tune(self) -> Summary:
        """Run (or continue) the tuning; the driver must be open."""
        stopped_by = "budget"
        restored = False
        try:
            # inside the loop's way out: a signal landing just after the values were read
            # and journaled still has them put back
            if self.before is None:
                self._capture_before()
            self._claim()
            if not any(r.kind == BASELINE for r in self.records):
                rec = self._one(BASELINE, 0, self.profile.baseline)
                if rec.status != OK:
                    raise SafetyStop(f"the baseline trial {rec.status.value}: {rec.error}; "
                                     "not tuning a machine whose known-good settings do not "
                                     "complete a trial")
            # after a crash between the baseline and the start trial, resume runs it; a
            # run of a version that did not measure its start has learning trials here
            consecutive = 0
            if self.start is not None and \
                    not any(r.kind in (START, LEARN, VERIFY) for r in self.records):
                consecutive = 1 if self._start_trial().status == FAILED else 0
            stop = self.profile.stop
            while self.learned < self.trials:
                if stop.convergence is not None and \
                        self.learner.convergence() >= stop.convergence:
                    stopped_by = "convergence"
                    break
                rec = self._one(LEARN, self.learned + 1, self.learner.ask())
                if rec.status == ABORTED and self.profile.safety.on_abort == "stop":
                    raise SafetyStop(f"trial {rec.trial} aborted: {rec.error}")
                # an aborted trial is a bad candidate; a failed one a machine in trouble
                consecutive = consecutive + 1 if rec.status == FAILED else 0
                if consecutive >= self.profile.safety.max_failures:
                    raise DriverError(f"{consecutive} trial{'s' * (consecutive > 1)} in a "
                                      f"row failed; last: {rec.error}")
                if rec.status == FAILED and self._link_failed:
                    self._wait_out(consecutive)
            self._checkpoint_due(force=True)
            if stop.verify and not any(r.kind == VERIFY for r in self.records):
                self._one(VERIFY, self.learned, self.learner.recommend())
        except CarlatuneError as err:
            if self.before is None:  # refused or failed before anything was written
                raise
            restored = self.restore()
            self._last_checkpoint()
            if not restored:
                # a machine left on untested values outranks whatever stopped the run
                raise SafetyStop(f"{err}; and {self.not_put_back()}") from err
            raise
        except KeyboardInterrupt as err:
            if self.before is None:  # nothing was read, so nothing was written
                raise
            name = err.signal_name if isinstance(err, Interrupted) else "SIGINT"
            with shielded("the restore"):  # from the line that announces it on
                log.warning("interrupted by %s: putting back the values from before the "
                            "run", name)
                restored = self.restore()
            self._last_checkpoint()
            if not restored:  # exit 5, not 130: the machine needs looking at
                raise SafetyStop(f"interrupted by {name}; and {self.not_put_back()}") from err
            # the command's last line says what was put back (carlatune.cli)
            if isinstance(err, Interrupted):
                err.put_back = put_back_text(self._unverified)
                raise
            raise Interrupted(name, put_back_text(self._unverified)) from err
        except Exception as err:
            # a bug, or the computer failing (a full disk): the values go back all the
            # same, and a machine left off them outranks the bug as the run's end (exit 5)
            if self.before is None:
                raise
            restored = self.restore()
            self._last_checkpoint()
            if not restored:
                raise SafetyStop(f"{type(err).__name__}: {err}; and "
                                 f"{self.not_put_back()}") from err
            raise
        except BaseException:
            if self.before is not None:
                self.restore()
                self._last_checkpoint()
            raise
        restored = self.restore()
        return self.summary(stopped_by, restored)

    def _start_trial(self) -> TrialRecord:
        """The start values on their own (trial 0, as the baseline). A start that does not
        complete is no reason to stop: the search goes on, and the recommendation leaves
        it out (it lost). ``safety.on_abort: stop`` still stops on its abort."""
        assert self.start is not None
        rec = self._one(START, 0, dict(self.start))
        if rec.status == OK:
            return rec
        if rec.status == ABORTED and self.profile.safety.on_abort == "stop":
            raise SafetyStop(f"the start trial aborted: {rec.error}")
        log.warning("the start trial %s (%s): the run goes on; the start values are not "
                    "recommended", rec.status.value, rec.error)
        if rec.status == FAILED and self._link_failed:
            self._wait_out(1)
        return rec

    def _wait_out(self, failed: int) -> None:
        """After a trial that failed on the link to the machine (connection refused or
        lost, no answer), wait before the next: an outage of a few seconds then costs a few
        failed trials spread over it, not ``max_failures`` of them in a second."""
        wait = backoff(failed)
        log.warning("the link to the machine failed (%s of %s trials in a row); the next "
                    "trial in %s s", failed, self.profile.safety.max_failures,
                    _seconds(wait))
        self.outage_clock.sleep(wait)

    def _last_checkpoint(self) -> None:
        """On the way out of a stopped run, after the restore: bring the checkpoint up to
        date for export, without letting a failing write hide why the run stopped."""
        try:
            self._checkpoint_due(force=True)
        except Exception as err:  # the journal has every trial; resume rebuilds from it
            log.warning("could not write the checkpoint on the way out: %s", err)

    def restore(self) -> bool:
        """Put back every written channel's value from before the run, read them back where
        the medium can, and journal the outcome of each attempt. A failed attempt is tried
        again, 0.5 s doubling up to 5 s later, until ``safety.restore_window`` has passed;
        each wait is said on stderr. The window and the waits are on ``outage_clock``.
        Shielded: a terminating signal does not cut it short. Never raises: it runs on
        every way out."""
        if self.before is None:  # nothing was read, so nothing was written
            return True
        with shielded("the restore"):
            return self._restore_in_window()

    def _restore_in_window(self) -> bool:
        window = self.profile.safety.restore_window
        clock = self.outage_clock
        started = clock.now()
        attempt = 0
        while True:
            attempt += 1
            if self._restore_once(attempt):
                return True
            left = window - (clock.now() - started)
            if left <= 0 or not self.driver.is_open:
                break
            wait = min(backoff(attempt), left)
            log.warning("could not put back the values from before the run (%s); trying "
                        "again in %s s, for %s s more", self._restore_error,
                        _seconds(wait), _seconds(left))
            clock.sleep(wait)
        log.error("could not put back the values from before the run: %s",
                  self._restore_error)
        return False

    def not_put_back(self) -> str:
        """What a failed restore left: the channels to check on the machine, and why."""
        names = ", ".join(self._not_put_back) or "none"
        return (f"the values from before the run could not be put back on {names} within "
                f"the {_seconds(self.profile.safety.restore_window)} s restore window "
                f"({self._restore_attempts} attempt{'s' * (self._restore_attempts != 1)}; "
                f"last: {self._restore_error}): check them on the machine now")

    def _restore_once(self, attempt: int) -> bool:
        before = self.before
        assert before is not None
        values = dict(before.values)
        ok, error, unverified, missing = False, None, list(values), list(values)
        verified: bool | None = False
        try:
            if self.driver.is_open:
                outcome = put_back(self.driver, self.profile, before, self.holding)
                self.holding = outcome.position or self.holding
                ok, error = outcome.ok, outcome.error
                unverified, missing = list(outcome.unverified), list(outcome.missing)
                # True: every channel read back right; None: right as far as the medium
                # tells, the rest sent, not verified; False: not sent, or read back wrong
                verified = (None if unverified else True) if ok else False
            else:
                error = "driver was not open"
        except Exception as err:  # the outcome is journaled and reported, never raised
            error = str(err)
        append_record(self.run.journal_path, RestoreRecord(
            written=values, status=OK if ok else FAILED, error=error, verified=verified,
            unverified=tuple(unverified), not_put_back=tuple(missing), attempt=attempt,
            ended=_now()))
        self._restore_error = error
        self._unverified = unverified if ok else []
        self._not_put_back = [] if ok else missing
        self._restore_attempts = attempt
        return ok

    def summary(self, stopped_by: str, restored: bool) -> Summary:
        verify = [r for r in self.records if r.kind == VERIFY]
        base = [r for r in self.records if r.kind == BASELINE]
        start = next((r for r in self.records if r.kind == START), None)
        return Summary(
            run_dir=str(self.run.path), trials=self.learned,
            best=self.learner.recommend(),
            best_reward=verify[-1].measured_reward if verify else self.best_seen,
            baseline_reward=base[0].measured_reward if base else None,
            failed=sum(1 for r in self.learn_records() if r.status != OK),
            stopped_by=stopped_by, restored=restored, unverified=list(self._unverified),
            not_put_back=[] if restored else list(self._not_put_back),
            restore_failure=None if restored else self.not_put_back(),
            verified=bool(verify), baseline=dict(self.profile.baseline),
            start=dict(start.candidate) if start is not None else None,
            start_reward=start.measured_reward if start is not None else None,
            start_status=start.status.value if start is not None else None,
            start_error=start.error if start is not None else None)
