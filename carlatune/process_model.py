"""Process models for rehearsing a user's own profile: ``carlatune dry-run PROFILE --model``.

A model is given inline (``SPEC``) or as a YAML file, and the dry run runs the profile
against the process plant (``drivers/sim/process.py``) with that model, under the
profile's own channel names::

    fopdt:K=2,T=5,L=0.5
    sopdt:K=2,T1=5,T2=1,L=0.5,noise=0.1
    integrating:K=0.1,L=1,form=ideal,channels.kp=P_GAIN

    # model.yaml (what an identification writes)
    kind: sopdt
    K: 2.0
    T1: 5.0
    T2: 1.0
    L: 0.5
    noise: 0.1              # optional keys: OPTIONS below
    channels: {kp: P_GAIN}  # optional: role -> the profile's channel name
    fit: {...}              # optional, read by no plant: what `identify` found (RECORDS)

Each kind needs its parameters (:data:`PARAMETERS`, an integrating model's lag ``T`` is
optional); the other keys are the plant's options of the same names. The channels the
profile writes and reads are matched to the plant's roles (:func:`plant_config`); a model's
``channels`` names those that cannot be recognized.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from carlatune.drivers.sim.process import (
    DEFAULT_LIMITS,
    DERIVATIVES,
    FORMS,
    GAIN_ROLES,
    MODELS,
    OPTIONAL_PARAMETERS,
    ROLES,
    Process,
)
from carlatune.errors import UsageError
from carlatune.metrics import METRICS
from carlatune.names import suggest
from carlatune.profile.model import Profile
from carlatune.trial import written_values
from carlatune.yamlload import Path_, key_text, line_of, read_yaml

#: kind -> its parameters and what each means, for messages and docs
PARAMETERS: dict[str, dict[str, str]] = {
    "fopdt": {"K": "process gain", "T": "time constant, s", "L": "dead time, s"},
    "sopdt": {"K": "process gain", "T1": "first time constant, s",
              "T2": "second time constant, s", "L": "dead time, s"},
    "integrating": {"K": "rate of pv per unit of output, 1/s", "L": "dead time, s",
                    "T": "optional lag, s"},
}
#: the plant's options a model may set besides its parameters: numbers, then words
NUMBERS = ("noise", "umin", "umax", "N", "setpoint", "bias", "dt")
WORDS: dict[str, tuple[str, ...]] = {"form": FORMS, "derivative": DERIVATIVES}
OPTIONS = (*NUMBERS, *WORDS)
FILE_SUFFIXES = (".yaml", ".yml")
#: a model file's sections that no plant reads: what ``carlatune identify`` found (the
#: fit, the rules' gains; :mod:`carlatune.identify.modelfile`)
RECORDS = ("fit", "rules", "best_rule")
PLANT = "process"


@dataclass(frozen=True)
class ProcessModel:
    """A parsed model: its kind, parameters, further plant options and named channels."""

    kind: str
    parameters: dict[str, float]
    options: dict[str, Any] = field(default_factory=dict)
    channels: dict[str, str] = field(default_factory=dict)
    #: the SPEC or file as given, for messages and the run's meta.json
    given: str = ""


class _Where:
    """How errors name a key: ``--model 'fopdt:K=2': K: ...`` or ``model.yaml:3: K: ...``."""

    def __init__(self, given: str, lines: Mapping[Path_, int] | None = None) -> None:
        self.given, self.lines = given, lines

    def error(self, key: str | Path_ | None, message: str, *, named: bool = True
              ) -> UsageError:
        """``named``: the message names the key itself (only its line is added)."""
        path: Path_ = (key,) if isinstance(key, str) else (key or ())
        what = f"{key_text(path)}: " if path and named else ""
        if self.lines is None:
            return UsageError(f"--model {self.given!r}: {what}{message}")
        line = line_of(self.lines, path)
        return UsageError(f"{self.given}{f':{line}' if line else ''}: {what}{message}")


def parse_model(spec: str) -> ProcessModel:
    """A model from ``SPEC`` (``kind:key=value,...``) or a model file; a bad one is one
    :class:`UsageError` naming the key."""
    text = spec.strip()
    if text.endswith(FILE_SUFFIXES) or Path(text).is_file():
        return _from_file(Path(text))
    where = _Where(spec)
    kind, _, rest = text.partition(":")
    values: dict[str, Any] = {}
    channels: dict[str, Any] = {}
    for item in (rest.split(",") if rest.strip() else []):
        key, eq, value = (part.strip() for part in item.partition("="))
        if not eq or not key or not value:
            raise where.error(None, f"{item.strip()!r} is not key=value")
        role = key.removeprefix("channels.")
        target, name = (channels, role) if role != key else (values, key)
        if name in target:
            raise where.error(key, "given twice")
        target[name] = value if target is channels or key in WORDS else _number(where, key,
                                                                                 value)
    return _model(where, kind.strip(), values, channels, spec)


def _number(where: _Where, key: str, value: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise where.error(key, f"{value!r} is not a number") from None
    if not math.isfinite(number):
        raise where.error(key, f"{value!r} is not a finite number")
    return number


def _from_file(path: Path) -> ProcessModel:
    if not path.is_file():
        raise UsageError(f"--model {str(path)!r}: no such model file")
    doc = read_yaml(path, "model file")
    data = doc.data
    where = _Where(str(path), doc.lines)
    if not isinstance(data, Mapping):
        raise where.error(None, "a model file is a mapping (kind: fopdt, K: ..., ...)")
    values = {k: v for k, v in data.items() if k not in RECORDS}
    kind = values.pop("kind", None)
    if not isinstance(kind, str):
        raise where.error("kind", f"required: one of {', '.join(MODELS)}")
    channels = values.pop("channels", None) or {}
    if not isinstance(channels, Mapping):
        raise where.error("channels", "a mapping of role -> channel name")
    for key, value in values.items():
        if key in WORDS:
            if not isinstance(value, str):
                raise where.error(key, f"one of {', '.join(WORDS[key])}, got {value!r}")
        elif not (isinstance(value, int | float) and not isinstance(value, bool)
                  and math.isfinite(value)):
            raise where.error(str(key), f"must be a number, got {value!r}")
    return _model(where, kind, values, dict(channels), str(path))


def _model(where: _Where, kind: str, values: Mapping[str, Any], channels: Mapping[str, Any],
           given: str) -> ProcessModel:
    if kind not in MODELS:
        raise where.error("kind", f"unknown model {kind!r}{suggest(kind, MODELS)}; models: "
                                  f"{', '.join(MODELS)} (e.g. fopdt:K=2,T=5,L=0.5)")
    wanted = PARAMETERS[kind]
    known = (*wanted, *OPTIONS)
    for key in values:
        if key not in known:
            raise where.error(str(key), f"unknown key{suggest(str(key), known)}; {kind} takes "
                                        f"{', '.join(wanted)} and {', '.join(OPTIONS)}, "
                                        "channels.ROLE")
    for key, what in wanted.items():
        if key not in values and key not in OPTIONAL_PARAMETERS.get(kind, ()):
            raise where.error(key, f"{kind} needs {key} ({what})", named=False)
    for key, choices in WORDS.items():
        if key in values and values[key] not in choices:
            value = str(values[key])
            raise where.error(key, f"{value!r} is none of {', '.join(choices)}"
                                   f"{suggest(value, choices)}")
    for role, name in channels.items():
        if role not in ROLES:
            raise where.error(f"channels.{role}", f"unknown role{suggest(str(role), ROLES)}; "
                                                  f"roles: {', '.join(ROLES)}")
        if not isinstance(name, str) or not name:
            raise where.error(f"channels.{role}", f"a channel name, got {name!r}")
    parameters = {k: float(v) for k, v in values.items() if k in wanted}
    options = {k: (v if k in WORDS else float(v)) for k, v in values.items() if k in OPTIONS}
    model = ProcessModel(kind, parameters, options, {str(r): n for r, n in channels.items()},
                         given)
    # the plant's own checks of the values (K > 0, umin < umax, ...), its set-point limits
    # widened as plant_config widens them
    sp = options.get("setpoint", 50.0)
    try:
        Process(model=kind, **parameters, **options,
                limits={"sp": [min(0.0, sp), max(100.0, sp)]})
    except UsageError as err:
        message = str(err).removeprefix(f"plant {PLANT!r}: ")
        key = message.split(" ", 1)[0].rstrip(":")
        raise where.error(key if key in values else None, message, named=False) from None
    return model


# -- a model under a profile's channel names ----------------------------------------------
ERROR_METRICS = frozenset(m for m, spec in METRICS.items() if spec.needs_reference)


def channel_roles(model: ProcessModel, profile: Profile) -> dict[str, str]:
    """The plant's role -> channel name, matched to what ``profile`` writes and reads: the
    model's ``channels`` first; a written channel named as a gain role (or written by a
    parameter named so) is that gain, the channel the excitation steps the set-point; a
    signal read from ``pv``/``u`` (or named so) is that output, else the signal an error
    metric scores is pv, the one ``effort`` scores u, and a term's ``reference`` signal
    the working set-point; ``identify.bump``'s channels are the manual mode's."""
    if profile.trial.start is not None:
        raise profile.error(("trial", "start"), f"--model: the process plant runs its own loop "
                            f"and has no start input ({profile.trial.start!r}); a profile for "
                            "a drive that runs its own PID has `trial.start: null`")
    roles = dict(model.channels)
    stepped = {c for x in profile.trial.excitation for c in x.write}
    by_channel = {p.write: p.name for p in profile.parameters.values() if p.write}
    inputs = ("kp", "ki", "kd", "sp")
    for channel, path in profile.written_channels().items():
        if channel in roles.values():
            continue
        named = by_channel.get(channel)
        if channel in inputs and channel not in roles:
            roles[channel] = channel
        elif named is not None and named in GAIN_ROLES and named not in roles:
            roles[named] = channel
        elif channel in stepped and "sp" not in roles:
            roles["sp"] = channel
        else:
            raise profile.error(path, f"--model: channel {channel!r} is none of the process "
                                      f"plant's inputs ({', '.join(inputs)}); name its role "
                                      f"in the model (channels.ROLE={channel})")
    bump = profile.identify.bump
    # the drive's manual mode, which `identify --bump` writes (the plant's manual is 1)
    manual = {} if bump is None else {"mode": bump.mode, "u_manual": bump.output}
    terms = profile.reward.terms
    scored = {t.signal for t in terms if t.metric in ERROR_METRICS}
    effort = {t.signal for t in terms if t.metric == "effort"}
    references = {t.reference for t in terms if t.reference is not None}
    for signal in profile.signals.values():
        channel = signal.read
        # a role's channel: an output, or an input read back under its name
        if channel in {*roles.values(), *manual.values(),
                       *(r for r in inputs if r not in roles)}:
            continue
        for role, matches in (("pv", channel == "pv" or signal.name == "pv"),
                              ("u", channel == "u" or signal.name == "u"),
                              ("pv", signal.name in scored),
                              ("u", signal.name in effort),
                              ("sp_active", signal.name in references)):
            if matches and role not in roles:
                roles[role] = channel
                break
        else:
            raise profile.error(("signals", signal.name, "read"),
                                f"--model: channel {channel!r} is none of the process plant's "
                                "outputs (pv, u, sp_active, or an input read back); name its "
                                f"role in the model (channels.ROLE={channel})")
    for role, channel in manual.items():
        if role not in roles and channel not in roles.values():
            roles[role] = channel
    return roles


def plant_config(model: ProcessModel, profile: Profile) -> dict[str, Any]:
    """The ``driver.sim`` section of the dry run: the process plant with the model, the
    profile's channel names, limits covering the profile's ranges (the drive's own are
    checked at ``run``, against its map), the baselines as what the drive holds and the
    set-point the trial returns to as its operating point."""
    roles = channel_roles(model, profile)
    channel_of = {r: roles.get(r, r) for r in ("kp", "ki", "kd", "sp")}
    held = written_values(profile, profile.baseline)
    limits: dict[str, list[float]] = {}
    gains: dict[str, float] = {}
    for role in GAIN_ROLES:
        low, high = DEFAULT_LIMITS[role]
        channel = channel_of[role]
        for p in profile.parameters.values():
            if p.write == channel:
                low, high = min(low, p.low), max(high, p.high)
        if channel in held:
            gains[role] = held[channel]
            low, high = min(low, held[channel]), max(high, held[channel])
        limits[role] = [low, high]
    sp = channel_of["sp"]
    stepped = [x.write[sp] for x in sorted(profile.trial.excitation, key=lambda x: x.at)
               if sp in x.write]
    setpoint = model.options.get("setpoint")
    if setpoint is None:
        setpoint = profile.safety.restore.get(sp, stepped[-1] if stepped else 50.0)
    values = [*stepped, setpoint, profile.safety.abort_writes.get(sp, setpoint)]
    low, high = DEFAULT_LIMITS["sp"]
    limits["sp"] = [min(low, *values), max(high, *values)]
    options: dict[str, Any] = {"model": model.kind, **model.parameters, **model.options,
                               "setpoint": float(setpoint), "gains": gains,
                               "channels": roles, "limits": limits}
    return {"plant": PLANT, "options": options}


def meta_record(model: ProcessModel, config: Mapping[str, Any]) -> dict[str, Any]:
    """What a run's meta.json keeps of its model: as given, and the plant it made (which
    ``resume`` rebuilds, whatever became of a model file)."""
    return {"given": model.given, "kind": model.kind, "sim": dict(config)}
