"""The declarative definition of a profile: one source for validation, JSON Schema and docs.

Each key is a :class:`Field` with its type, bounds, default and a line of documentation.
:func:`validate` walks a parsed YAML document against it and returns plain data with the
defaults filled in, or raises :class:`ProfileError` naming the key path and file line.
:func:`json_schema` and :func:`markdown_reference` render the same definitions, so the
editor schema and ``docs/profiles.md`` cannot drift from what the loader accepts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from carlatune.errors import ProfileError
from carlatune.names import suggest
from carlatune.yamlload import Path_, key_text, line_of

_NO_DEFAULT: Any = object()

#: the longest time a profile may give (a trial, a wait, a moment in a trial): a day
MAX_SECONDS = 86400.0
#: the most learning trials a run may ask for
MAX_TRIALS = 1_000_000
#: the largest magnitude of any number in a profile: engineering units, gains and weights
#: are far below it, and arithmetic on them (a range, a weighted sum) stays finite
MAX_MAGNITUDE = 1e12


@dataclass(frozen=True)
class Field:
    """One key of a profile.

    ``kind`` is one of: str, number, integer, boolean, object (fixed keys in ``fields``),
    map (free keys, each value a ``values`` field), list (items are ``values``), any.
    """

    kind: str
    doc: str
    required: bool = False
    default: Any = _NO_DEFAULT
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: float | None = None
    choices: tuple[str, ...] | None = None
    fields: Mapping[str, Field] = field(default_factory=dict)
    values: Field | None = None
    min_items: int = 0
    nullable: bool = False

    def has_default(self) -> bool:
        return self.default is not _NO_DEFAULT


def _num(doc: str, **kw: Any) -> Field:
    return Field("number", doc, **kw)


def _str(doc: str, **kw: Any) -> Field:
    return Field("str", doc, **kw)


METRICS_DOC = ("a metric name, see the metric table below")

TERM = Field("object", "One weighted term of the reward.", fields={
    "metric": _str(METRICS_DOC, required=True),
    "signal": _str("The recorded signal the metric is computed over.", required=True),
    "weight": _num("Multiplies the metric; negative for costs (larger reward is better).",
                   default=1.0),
    "setpoint": _num("Constant reference for error metrics (iae, ise, itae, overshoot, "
                     "settling_time, rise_time, steady_state_error).", nullable=True,
                     default=None),
    "reference": _str("Recorded signal used as the reference instead of `setpoint`.",
                      nullable=True, default=None),
    "threshold": _num("Level for event metrics (first_time, time_above, time_below).",
                      nullable=True, default=None),
    "band": _num("Settling band, as a fraction of the step size.", default=0.02,
                 exclusive_minimum=0.0),
    "after": _num("Only samples from this many seconds after the trial's start count.",
                  default=0.0, minimum=0.0, maximum=MAX_SECONDS),
    "transform": _str("Applied to the metric before weighting: `none`, or `gaussian`: "
                      "exp(-c (m - target)^2) (the linear motor's time reward).",
                      default="none", choices=("none", "gaussian")),
    "target": _num("`gaussian` transform: the target value.", default=0.0),
    "c": _num("`gaussian` transform: the sharpness constant.", default=1.0,
              exclusive_minimum=0.0),
})

PROFILE = Field("object", "A tuning job on one machine.", fields={
    "name": _str("Short name of the profile (used for run directories).", required=True),
    "description": _str("What this profile tunes and why.", default=""),
    "machine": _str("The simulated machine this profile stands for: a plant or a sim "
                    "profile; `dry-run` of a field-bus profile runs against it.", default=""),
    "seed": Field("integer", "Seed of the learner (and of a simulated plant).", default=0,
                  minimum=0),
    "driver": Field("map", "Exactly one driver and its settings: `sim:`, `modbus:`, `can:` "
                    "(see docs/drivers.md for each driver's keys).", required=True,
                    values=Field("object", "the driver's own settings, validated by it",
                                 fields={}), min_items=1),
    "parameters": Field("map", "The tuned parameters, by name.", required=True, min_items=1,
                        values=Field("object", "One tuned parameter.", fields={
        "low": _num("Lower bound, engineering units.", required=True),
        "high": _num("Upper bound, engineering units.", required=True),
        "baseline": _num("The current, known-good value: measured first, written back "
                         "at the end.", required=True),
        "unit": _str("Unit, for display and export.", default=""),
        "write": _str("Driver input channel the value is written to (default: the "
                      "parameter's name; `null` when only a derivation uses it).",
                      nullable=True, default=""),
        "max_step": _num("Largest change of the written value in one write (safety): a "
                         "larger move between trials is made as a ramp of such steps, one "
                         "sample period apart, so the machine never sees a bump.",
                         nullable=True, default=None, exclusive_minimum=0.0),
        "doc": _str("What the parameter is.", default=""),
    })),
    "derived": Field("map", "Values computed from the tuned parameters and written too "
                     "(e.g. PID gains from a slip factor, thesis eq 6.14).", default={},
                     values=Field("object", "One derivation.", fields={
        "using": _str("A registered derivation (see `carlatune profiles derivations`).",
                      required=True),
        "options": Field("map", "Constants of the derivation.", default={},
                         values=_num("a constant")),
        "writes": Field("map", "Derivation output name -> driver input channel.",
                        required=True, min_items=1, values=_str("channel name")),
    })),
    "signals": Field("map", "Signals recorded during a trial, by name.", required=True,
                     min_items=1, values=Field("object", "One recorded signal.", fields={
        "read": _str("Driver output channel (default: the signal's name).", default=""),
        "unit": _str("Unit, for display.", default=""),
        "low": _num("Envelope: a reading below aborts the trial.", nullable=True,
                    default=None),
        "high": _num("Envelope: a reading above aborts the trial.", nullable=True,
                     default=None),
    })),
    "trial": Field("object", "How one trial is run.", required=True, fields={
        "settle": _num("Seconds to wait after writing the parameters.", default=0.0,
                       minimum=0.0, maximum=MAX_SECONDS),
        "duration": _num("Longest recording, seconds.", required=True,
                         exclusive_minimum=0.0, maximum=MAX_SECONDS),
        "sample_rate": _num("Samples per second.", required=True, exclusive_minimum=0.0,
                            maximum=10000.0),
        "start": _str("Input channel whose rising edge starts a trial (`null`: none).",
                      nullable=True, default="start"),
        "excitation": Field("list", "Timed writes during the trial.", default=[],
                            values=Field("object", "One timed write.", fields={
            "at": _num("Seconds after the start.", required=True, minimum=0.0,
                       maximum=MAX_SECONDS),
            "write": Field("map", "Channel -> value.", required=True, min_items=1,
                           values=_num("value")),
        })),
        "end_when": Field("list", "Conditions that end the recording early (any of them).",
                          default=[], values=Field("object", "One end condition.", fields={
            "signal": _str("A recorded signal.", required=True),
            "above": _num("Ends when the signal is at or above this.", nullable=True,
                          default=None),
            "below": _num("Ends when the signal is at or below this.", nullable=True,
                          default=None),
            "after": _num("Not before this many seconds.", default=0.0, minimum=0.0,
                          maximum=MAX_SECONDS),
        })),
        "rest": _num("Seconds to wait after a trial, before the next.", default=0.0,
                     minimum=0.0, maximum=MAX_SECONDS),
    }),
    "reward": Field("object", "How a trial is scored (larger is better).", required=True,
                    fields={
        "terms": Field("list", "Weighted metric terms, summed.", required=True,
                       min_items=1, values=TERM),
        "failed": _num("Reward journaled (and plotted) for a failed or aborted trial, "
                       "which the learner is told failed (`null`: the worst reward seen "
                       "so far).", nullable=True, default=None),
    }),
    "learner": Field("object", "The learner and its options.", default={}, fields={
        "type": _str("carla-budget (the default), carla, escarla, cala, hoo "
                     "(docs/algorithms.md).", default="carla-budget"),
        "options": Field("map", "Options of the learner, as keywords.", default={},
                         values=Field("any", "an option value")),
    }),
    "safety": Field("object", "What ends a trial or the run (docs/safety.md).", default={},
                    fields={
        "watchdog": _num("Longest a reading may take, seconds; a slower one (a stale or "
                         "silent machine) ends the run with a safety stop.", nullable=True,
                         default=None, exclusive_minimum=0.0, maximum=3600.0),
        "max_failures": Field("integer", "Failed trials in a row that end the run; after a "
                              "trial that failed on the link to the machine (connection "
                              "refused or lost, no answer) the next waits 0.5 s, doubling "
                              "up to 5 s.", default=3, minimum=1, maximum=1000),
        "on_abort": _str("After a trial aborted by a signal envelope: `continue` tuning, or "
                         "`stop` the run.", default="continue", choices=("continue", "stop")),
        "abort_writes": Field("map", "Channel -> value written right after an aborted "
                              "trial (e.g. a restart command).", default={},
                              values=_num("value")),
        "restore_window": _num("Seconds of wall-clock time the restore keeps trying to put "
                               "back the values from before the run while the machine "
                               "does not answer, reconnecting 0.5 s, doubling up to 5 s, "
                               "apart; past it the run ends with a safety stop (0: one "
                               "try).", default=60.0, minimum=0.0, maximum=86400.0),
        "sample_lag": _num("How far a trial's sampling may fall behind its schedule, in "
                           "sample periods, before the trial is stopped and journaled "
                           "failed (`sampling fell behind: 0.31 s per sample at 10 Hz`): a "
                           "link too slow for `trial.sample_rate`. Samples are stamped with "
                           "the time they were read either way (`null`: never stopped).",
                           nullable=True, default=10.0, exclusive_minimum=0.0,
                           maximum=1e6),
        "owner": _str("A spare input channel the run writes a random token into after it "
                      "reads what the machine holds, and reads back before each trial: "
                      "another value there (another program, a second tuner on another "
                      "computer) stops the run with a safety stop; put back at the end as "
                      "every written channel. It must be readable and hold whole numbers "
                      "(a spare 16-bit register; docs/safety.md). `null`: no token.",
                      nullable=True, default=None),
        "restore": Field("map", "Channel -> value put back at the end where the machine "
                         "cannot be read before the run (a CAN command, a write-only "
                         "register); a channel that can be read is put back at the value "
                         "read (docs/safety.md).", default={}, values=_num("value")),
    }),
    "identify": Field("object", "What `carlatune identify` may do besides its set-point "
                      "step (docs/commissioning.md).", default={}, fields={
        "bump": Field("object", "An output bump in manual mode (`carlatune identify "
                      "--bump`): the drive is switched to manual holding the output it "
                      "has, held there, and the output bumped; both channels are read "
                      "first and put back, the mode first.", nullable=True, default=None,
                      fields={
            "mode": _str("The input channel that switches the drive between automatic and "
                         "manual; it must read back.", required=True),
            "manual": _num("The value of `mode` that is manual.", required=True),
            "output": _str("The input channel of the output the drive holds in manual; it "
                           "must read back.", required=True),
            "size": _num("The bump, added to the output the drive holds (its units; "
                         "negative: down). Refused before the first write if it would "
                         "leave the output's limits.", required=True),
            "hold": _num("Seconds recorded in manual at the output held, before the bump: "
                         "the record must show the loop at rest there.", default=5.0,
                         minimum=0.0, maximum=MAX_SECONDS),
        }),
    }),
    "stop": Field("object", "When the run ends.", default={}, fields={
        "trials": Field("integer", "Number of learning trials.", default=100, minimum=1,
                        maximum=MAX_TRIALS),
        "convergence": _num("Stop early once the learner's convergence reaches this.",
                            nullable=True, default=None, exclusive_minimum=0.0,
                            maximum=1.0),
        "verify": Field("boolean", "Run one last trial with the recommended values, so "
                        "the export has measured metrics for them.", default=True),
    }),
})


class Validator:
    """Walks data against a :class:`Field`, naming the file and line of any problem."""

    def __init__(self, lines: Mapping[Path_, int], source: str | None) -> None:
        self.lines = lines
        self.source = source

    def fail(self, path: Path_, message: str) -> ProfileError:
        return ProfileError(message, path=self.source, line=line_of(self.lines, path),
                            key=key_text(path))

    def check(self, value: Any, spec: Field, path: Path_) -> Any:
        if value is None:
            if spec.nullable:
                return None
            raise self.fail(path, "must not be empty")
        kind = spec.kind
        if kind == "any":
            return value
        if kind == "str":
            if not isinstance(value, str):
                raise self.fail(path, f"expected text, got {_type(value)}")
            if spec.choices and value not in spec.choices:
                raise self.fail(path, f"{value!r} is not one of {', '.join(spec.choices)}"
                                      f"{suggest(value, spec.choices)}")
            return value
        if kind == "boolean":
            if not isinstance(value, bool):
                raise self.fail(path, f"expected true or false, got {_type(value)}")
            return value
        if kind in ("number", "integer"):
            return self._number(value, spec, path)
        if kind == "list":
            if not isinstance(value, list):
                raise self.fail(path, f"expected a list, got {_type(value)}")
            if len(value) < spec.min_items:
                raise self.fail(path, f"needs at least {spec.min_items} item(s)")
            assert spec.values is not None
            return [self.check(v, spec.values, (*path, i)) for i, v in enumerate(value)]
        if kind == "map":
            if not isinstance(value, dict):
                raise self.fail(path, f"expected a mapping, got {_type(value)}")
            if len(value) < spec.min_items:
                raise self.fail(path, f"needs at least {spec.min_items} entr"
                                      f"{'y' if spec.min_items == 1 else 'ies'}")
            assert spec.values is not None
            out = {}
            for k, v in value.items():
                if not isinstance(k, str):
                    raise self.fail(path, f"key {k!r} must be text")
                if spec.values.kind == "object" and not spec.values.fields:
                    # free-form section validated elsewhere (a driver's own settings)
                    if not isinstance(v, dict):
                        raise self.fail((*path, k), f"expected a mapping, got {_type(v)}")
                    out[k] = v
                else:
                    out[k] = self.check(v, spec.values, (*path, k))
            return out
        if kind == "object":
            if not isinstance(value, dict):
                raise self.fail(path, f"expected a mapping, got {_type(value)}")
            for k in value:
                if k not in spec.fields:
                    raise self.fail((*path, str(k)),
                                    f"unknown key{suggest(str(k), spec.fields)}")
            out = {}
            for name, sub in spec.fields.items():
                if name in value:
                    out[name] = self.check(value[name], sub, (*path, name))
                elif sub.required:
                    raise self.fail(path, f"missing required key {name!r}")
                elif sub.has_default():
                    out[name] = _copy_default(sub)
            return out
        raise AssertionError(f"unknown field kind {kind}")

    def _number(self, value: Any, spec: Field, path: Path_) -> float | int:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(path, f"expected a number, got {_type(value)}")
        if spec.kind == "integer" and not isinstance(value, int):
            raise self.fail(path, f"expected a whole number, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise self.fail(path, f"must be a finite number, not {value!r}")
        if abs(value) > MAX_MAGNITUDE:
            raise self.fail(path, f"{value!r} is beyond the largest magnitude a profile "
                                  f"takes ({MAX_MAGNITUDE:g})")
        if spec.minimum is not None and value < spec.minimum:
            raise self.fail(path, f"{value!r} is below the minimum {spec.minimum:g}")
        if spec.maximum is not None and value > spec.maximum:
            raise self.fail(path, f"{value!r} is above the maximum {spec.maximum:g}")
        if spec.exclusive_minimum is not None and value <= spec.exclusive_minimum:
            raise self.fail(path, f"{value!r} must be greater than {spec.exclusive_minimum:g}")
        return value if spec.kind == "integer" else float(value)


def _copy_default(spec: Field) -> Any:
    # an object's default {} stands for its fields' defaults; a nullable one's null is null
    if spec.kind == "object" and spec.default is not None:
        return {n: _copy_default(s) for n, s in spec.fields.items() if s.has_default()}
    d = spec.default
    return list(d) if isinstance(d, list) else dict(d) if isinstance(d, dict) else d


def _type(value: Any) -> str:
    return {bool: "true/false", int: "a number", float: "a number", str: "text",
            list: "a list", dict: "a mapping"}.get(type(value), type(value).__name__)


# -- renderings of the same definitions -------------------------------------------------------

def json_schema(spec: Field = PROFILE) -> dict[str, Any]:
    """JSON Schema (draft 2020-12) for editors, from the same definitions."""
    out = _json(spec)
    out["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    out["title"] = "carlatune profile"
    return out


def _json(spec: Field) -> dict[str, Any]:
    kinds = {"str": "string", "number": "number", "integer": "integer",
             "boolean": "boolean", "list": "array"}
    out: dict[str, Any] = {"description": spec.doc}
    if spec.kind in kinds:
        out["type"] = kinds[spec.kind]
    if spec.kind in ("object", "map"):
        out["type"] = "object"
    if spec.nullable and "type" in out:
        out["type"] = [out["type"], "null"]
    if spec.choices:
        out["enum"] = list(spec.choices)
    for k, attr in (("minimum", spec.minimum), ("maximum", spec.maximum),
                    ("exclusiveMinimum", spec.exclusive_minimum)):
        if attr is not None:
            out[k] = attr
    if spec.has_default() and spec.kind not in ("object",):
        out["default"] = spec.default
    if spec.kind == "object" and spec.fields:
        out["properties"] = {n: _json(s) for n, s in spec.fields.items()}
        out["additionalProperties"] = False
        req = [n for n, s in spec.fields.items() if s.required]
        if req:
            out["required"] = req
    if spec.kind == "map" and spec.values is not None:
        out["additionalProperties"] = _json(spec.values)
        if spec.min_items:
            out["minProperties"] = spec.min_items
    if spec.kind == "list" and spec.values is not None:
        out["items"] = _json(spec.values)
        if spec.min_items:
            out["minItems"] = spec.min_items
    return out


def markdown_reference(spec: Field = PROFILE) -> str:
    """The key reference of docs/profiles.md, one table row per key."""
    rows = ["| key | type | default | description |", "|---|---|---|---|"]
    _md(spec, "", rows)
    return "\n".join(rows) + "\n"


def _md(spec: Field, prefix: str, rows: list[str]) -> None:
    children: Mapping[str, Field] = {}
    if spec.kind == "object":
        children = spec.fields
    elif spec.kind == "map" and spec.values is not None and spec.values.fields:
        _md(spec.values, prefix + ".<name>", rows)
        return
    elif spec.kind == "list" and spec.values is not None and spec.values.fields:
        _md(spec.values, prefix + "[]", rows)
        return
    for name, sub in children.items():
        key = f"{prefix}.{name}" if prefix else name
        typ = sub.kind + (" or null" if sub.nullable else "")
        if sub.choices:
            typ += " (" + " / ".join(sub.choices) + ")"
        bounds = []
        if sub.minimum is not None:
            bounds.append(f">= {sub.minimum:g}")
        if sub.exclusive_minimum is not None:
            bounds.append(f"> {sub.exclusive_minimum:g}")
        if sub.maximum is not None:
            bounds.append(f"<= {sub.maximum:g}")
        if bounds:
            typ += ", " + ", ".join(bounds)
        if sub.required:
            default = "required"
        elif sub.has_default() and sub.kind not in ("object",):
            default = f"`{_show(sub.default)}`"
        else:
            default = ""
        rows.append(f"| `{key}` | {typ} | {default} | {sub.doc} |")
        if sub.kind in ("object", "map", "list"):
            _md(sub, key, rows)


def _show(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if value == "":
        return '""'
    return str(value)
