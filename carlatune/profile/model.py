"""The validated profile as frozen dataclasses: what the rest of carlatune consumes."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from carlatune.errors import ProfileError
from carlatune.yamlload import Path_, key_text, line_of


@dataclass(frozen=True)
class Parameter:
    name: str
    low: float
    high: float
    baseline: float
    unit: str
    write: str | None
    max_step: float | None
    doc: str


@dataclass(frozen=True)
class Derived:
    name: str
    using: str
    options: Mapping[str, float]
    writes: Mapping[str, str]


@dataclass(frozen=True)
class Signal:
    name: str
    read: str
    unit: str
    low: float | None
    high: float | None


@dataclass(frozen=True)
class Excitation:
    at: float
    write: Mapping[str, float]


@dataclass(frozen=True)
class EndCondition:
    signal: str
    above: float | None
    below: float | None
    after: float

    def holds(self, t: float, value: float) -> bool:
        if t < self.after:
            return False
        return (self.above is not None and value >= self.above) or (
            self.below is not None and value <= self.below)


@dataclass(frozen=True)
class Trial:
    settle: float
    duration: float
    sample_rate: float
    start: str | None
    excitation: tuple[Excitation, ...]
    end_when: tuple[EndCondition, ...]
    rest: float


@dataclass(frozen=True)
class Term:
    metric: str
    signal: str
    weight: float
    setpoint: float | None
    reference: str | None
    threshold: float | None
    band: float
    after: float
    transform: str
    target: float
    c: float


@dataclass(frozen=True)
class Reward:
    terms: tuple[Term, ...]
    failed: float | None


@dataclass(frozen=True)
class LearnerSpec:
    type: str
    options: Mapping[str, Any]


@dataclass(frozen=True)
class Safety:
    watchdog: float | None
    max_failures: int
    on_abort: str
    abort_writes: Mapping[str, float]
    #: values to put back where the machine cannot be read (carlatune/restore.py)
    restore: Mapping[str, float]
    #: wall-clock seconds the restore keeps trying while the machine does not answer
    restore_window: float = 60.0
    #: sample periods a trial's sampling may fall behind its schedule (None: no limit)
    sample_lag: float | None = 10.0
    #: the spare channel of the ownership token (carlatune/owner.py; None: no token)
    owner: str | None = None


@dataclass(frozen=True)
class Bump:
    """An output bump in manual mode (``identify.bump``, :mod:`carlatune.experiment`)."""

    mode: str
    manual: float
    output: str
    size: float
    hold: float


@dataclass(frozen=True)
class Identify:
    bump: Bump | None = None


@dataclass(frozen=True)
class Stop:
    trials: int
    convergence: float | None
    verify: bool


@dataclass(frozen=True)
class Profile:
    name: str
    description: str
    machine: str
    seed: int
    driver_kind: str
    driver_config: Mapping[str, Any]
    parameters: Mapping[str, Parameter]
    derived: Mapping[str, Derived]
    signals: Mapping[str, Signal]
    trial: Trial
    reward: Reward
    learner: LearnerSpec
    stop: Stop
    safety: Safety
    #: the file it came from (built-ins: inside the installed package)
    source: Path
    #: the exact text loaded, kept for the run directory's copy and the hash
    text: str
    #: key path -> line of ``text``, so that checks after loading (against the machine's
    #: channels, :mod:`carlatune.preflight`) can name the line as the loader does
    lines: Mapping[Path_, int] = field(default_factory=dict, repr=False, compare=False)
    #: what ``carlatune identify`` may do besides its set-point step
    identify: Identify = field(default_factory=Identify)

    def line_of(self, path: Path_) -> int | None:
        """The line of a key path in :attr:`text` (or of its nearest parent key)."""
        return line_of(self.lines, path)

    def written_channels(self) -> dict[str, Path_]:
        """Every input channel a run writes, with the key path that first names it, in the
        order the values from before the run are put back (carlatune/restore.py): tuned
        parameters and derived outputs, the excitation's and the abort writes' channels,
        the start edge, the ownership token's channel (the run's claim on the machine,
        given up last). A drive's mode channel (``identify.bump.mode``), where the
        excitation writes it (an output bump), comes before the excitation's others: the
        drive is back in automatic before its manual output is put back."""
        out: dict[str, Path_] = {}
        for p in self.parameters.values():
            if p.write is not None:
                out.setdefault(p.write, ("parameters", p.name, "write"))
        for d in self.derived.values():
            for output, channel in d.writes.items():
                out.setdefault(channel, ("derived", d.name, "writes", output))
        mode = self.mode_channel()
        if mode is not None:
            out.setdefault(mode, ("identify", "bump", "mode"))
        for i, x in enumerate(self.trial.excitation):
            for channel in x.write:
                out.setdefault(channel, ("trial", "excitation", i, "write", channel))
        for channel in self.safety.abort_writes:
            out.setdefault(channel, ("safety", "abort_writes", channel))
        if self.trial.start is not None:
            out.setdefault(self.trial.start, ("trial", "start"))
        if self.safety.owner is not None:
            out.setdefault(self.safety.owner, ("safety", "owner"))
        return out

    def mode_channel(self) -> str | None:
        """The drive's mode channel (``identify.bump.mode``) where this profile's trial
        writes it (the profile of an output bump), else None."""
        bump = self.identify.bump
        if bump is None or not any(bump.mode in x.write for x in self.trial.excitation):
            return None
        return bump.mode

    def error(self, path: Path_, message: str) -> ProfileError:
        """A :class:`ProfileError` naming this profile's file, the line and the key path,
        formatted as the loader's own."""
        return ProfileError(message, path=str(self.source), line=self.line_of(path),
                            key=key_text(path))

    @property
    def bounds(self) -> dict[str, tuple[float, float]]:
        return {p.name: (p.low, p.high) for p in self.parameters.values()}

    @property
    def max_steps(self) -> dict[str, float]:
        """Channel -> largest change of one write, for parameters that have one."""
        return {p.write: p.max_step for p in self.parameters.values()
                if p.write is not None and p.max_step is not None}

    @property
    def baseline(self) -> dict[str, float]:
        return {p.name: p.baseline for p in self.parameters.values()}
