"""Finding, parsing and validating profiles: built-in names or files on disk."""

from __future__ import annotations

import dataclasses
import hashlib
from importlib.resources import files
from pathlib import Path
from typing import Any

from carlatune.errors import ProfileError, UsageError
from carlatune.names import suggest
from carlatune.profile.model import (
    Bump,
    Derived,
    EndCondition,
    Excitation,
    Identify,
    LearnerSpec,
    Parameter,
    Profile,
    Reward,
    Safety,
    Signal,
    Stop,
    Term,
    Trial,
)
from carlatune.profile.schema import PROFILE, Validator
from carlatune.yamlload import key_text, parse_yaml, read_text

#: the most samples one trial records (duration x sample_rate)
MAX_SAMPLES = 1_000_000
#: the most writes of one ramp across a parameter's whole range (its max_step)
MAX_RAMP = 10_000


def builtin_dir() -> Path:
    """The folder of the built-in profiles (inside the installed package)."""
    return Path(str(files("carlatune.profiles")))


def builtin_names() -> list[str]:
    """Names of the built-in profiles (register maps and the like in maps/ excluded)."""
    return sorted(p.stem for p in builtin_dir().glob("*.yaml"))


def resolve(name_or_path: str | Path) -> Path:
    """A profile file from a path, or from a built-in name such as ``linear-motor``."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists() or "/" in str(name_or_path):
        if not candidate.is_file():
            raise UsageError(f"{candidate}: no such profile file")
        return candidate
    builtin = builtin_dir() / f"{name_or_path}.yaml"
    if builtin.is_file():
        return builtin
    names = builtin_names()
    raise UsageError(f"unknown profile {str(name_or_path)!r}{suggest(str(name_or_path), names)}"
                     f"; built-in: {', '.join(names) or 'none'}; or give a path to a file")


def load_profile(name_or_path: str | Path) -> Profile:
    path = resolve(name_or_path)
    return parse_profile(read_text(path, "profile"), source=path)


def parse_profile(text: str, *, source: Path) -> Profile:
    doc = parse_yaml(text, source)
    if not isinstance(doc.data, dict):
        raise ProfileError("a profile must be a mapping of keys", path=doc.source, line=1)
    v = Validator(doc.lines, doc.source)
    checked: dict[str, Any] = v.check(doc.data, PROFILE, ())
    return _build(checked, v, source, text)


def profile_hash(profile: Profile) -> str:
    return text_hash(profile.text)


def text_hash(text: str) -> str:
    """The hash of a profile's text (``profile_hash``), for checking a copy before it is
    parsed."""
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _build(doc: dict[str, Any], v: Validator, source: Path, text: str) -> Profile:
    # the metrics need numpy: imported once a profile is there to check, never to find one
    from carlatune.metrics import METRICS

    drivers = doc["driver"]
    if len(drivers) != 1:
        raise v.fail(("driver",), f"exactly one driver, got {', '.join(drivers)}")
    ((kind, config),) = drivers.items()

    params: dict[str, Parameter] = {}
    for name, p in doc["parameters"].items():
        where = ("parameters", name)
        if not p["low"] < p["high"]:
            raise v.fail((*where, "high"), f"high ({p['high']:g}) must be above low "
                                           f"({p['low']:g})")
        if not p["low"] <= p["baseline"] <= p["high"]:
            raise v.fail((*where, "baseline"), f"{p['baseline']:g} is outside "
                                               f"[{p['low']:g}, {p['high']:g}]")
        if p["max_step"] is not None and (p["high"] - p["low"]) / p["max_step"] > MAX_RAMP:
            raise v.fail((*where, "max_step"), f"{p['max_step']:g} would take more than "
                         f"{MAX_RAMP} writes to cross [{p['low']:g}, {p['high']:g}]")
        write = name if p["write"] == "" else p["write"]
        params[name] = Parameter(name, p["low"], p["high"], p["baseline"], p["unit"], write,
                                 p["max_step"], p["doc"])

    derived = {n: Derived(n, d["using"], dict(d["options"]), dict(d["writes"]))
               for n, d in doc["derived"].items()}

    signals: dict[str, Signal] = {}
    for name, s in doc["signals"].items():
        if s["low"] is not None and s["high"] is not None and not s["low"] < s["high"]:
            raise v.fail(("signals", name, "high"), "high must be above low")
        signals[name] = Signal(name, s["read"] or name, s["unit"], s["low"], s["high"])

    t = doc["trial"]
    ends = []
    for i, e in enumerate(t["end_when"]):
        _known_signal(v, ("trial", "end_when", i, "signal"), e["signal"], signals)
        if e["above"] is None and e["below"] is None:
            raise v.fail(("trial", "end_when", i), "needs 'above' or 'below'")
        ends.append(EndCondition(e["signal"], e["above"], e["below"], e["after"]))
    if t["duration"] * t["sample_rate"] > MAX_SAMPLES:
        raise v.fail(("trial", "sample_rate"), f"{t['sample_rate']:g} per second for "
                     f"{t['duration']:g} s is more than {MAX_SAMPLES} samples a trial")
    for i, x in enumerate(t["excitation"]):
        if x["at"] > t["duration"]:
            raise v.fail(("trial", "excitation", i, "at"),
                         f"{x['at']:g} s is after the trial's duration ({t['duration']:g} s)")
    trial = Trial(t["settle"], t["duration"], t["sample_rate"], t["start"],
                  tuple(Excitation(x["at"], dict(x["write"])) for x in t["excitation"]),
                  tuple(ends), t["rest"])

    terms = []
    for i, term in enumerate(doc["reward"]["terms"]):
        at: tuple[str | int, ...] = ("reward", "terms", i)
        metric = METRICS.get(term["metric"])
        if metric is None:
            raise v.fail((*at, "metric"), f"unknown metric {term['metric']!r}"
                                             f"{suggest(term['metric'], METRICS)}")
        _known_signal(v, (*at, "signal"), term["signal"], signals)
        if term["reference"] is not None:
            _known_signal(v, (*at, "reference"), term["reference"], signals)
        if metric.needs_reference and term["setpoint"] is None and term["reference"] is None:
            raise v.fail(at, f"metric {term['metric']!r} needs 'setpoint' or 'reference'")
        if metric.needs_threshold and term["threshold"] is None:
            raise v.fail(at, f"metric {term['metric']!r} needs 'threshold'")
        terms.append(Term(**term))
    reward = Reward(tuple(terms), doc["reward"]["failed"])

    learner = LearnerSpec(doc["learner"]["type"], dict(doc["learner"]["options"]))
    stop = Stop(doc["stop"]["trials"], doc["stop"]["convergence"], doc["stop"]["verify"])
    sd = doc["safety"]
    safety = Safety(sd["watchdog"], sd["max_failures"], sd["on_abort"],
                    dict(sd["abort_writes"]), dict(sd["restore"]),
                    float(sd["restore_window"]), sd["sample_lag"], sd["owner"])
    profile = Profile(doc["name"], doc["description"], doc["machine"], doc["seed"], kind,
                      config, params, derived, signals, trial, reward, learner, stop,
                      safety, source, text, dict(v.lines), _identify(doc["identify"], v))
    _spare_owner(profile, v)
    _own_bump_channels(profile, v)
    return profile


def _identify(doc: dict[str, Any], v: Validator) -> Identify:
    b = doc["bump"]
    if b is None:
        return Identify()
    where = ("identify", "bump")
    if b["size"] == 0:
        raise v.fail((*where, "size"), "a bump of 0 excites nothing: give its size in the "
                                       "output's units (negative: down)")
    if b["mode"] == b["output"]:
        raise v.fail((*where, "output"), f"channel {b['output']!r} is the mode channel too: "
                                         "the manual output is another channel")
    return Identify(Bump(b["mode"], float(b["manual"]), b["output"], float(b["size"]),
                         float(b["hold"])))


def _own_bump_channels(profile: Profile, v: Validator) -> None:
    """The bump's mode and output channels are the drive's own, written by nothing else of
    the profile (a gain or set-point channel named there is a mistake)."""
    bump = profile.identify.bump
    if bump is None:
        return
    written = profile.written_channels()
    for key, channel in (("mode", bump.mode), ("output", bump.output)):
        path = written.get(channel)
        if path is not None:
            raise v.fail(("identify", "bump", key), f"channel {channel!r} is written by the "
                                                    f"run ({key_text(path)}): the bump's "
                                                    f"{key} is a channel of its own")


def _spare_owner(profile: Profile, v: Validator) -> None:
    """The ownership token's channel is a spare one: written by nothing else of the run,
    whose writes would overwrite the token or be taken for another program's."""
    owner = profile.safety.owner
    if owner is None:
        return
    others = dataclasses.replace(profile, safety=dataclasses.replace(profile.safety,
                                                                     owner=None))
    path = others.written_channels().get(owner)
    if path is not None:
        raise v.fail(("safety", "owner"), f"channel {owner!r} is written by the run "
                                          f"({key_text(path)}): the token needs a spare "
                                          "channel that nothing else writes")


def _known_signal(v: Validator, path: tuple[str | int, ...], name: str,
                  signals: dict[str, Signal]) -> None:
    if name not in signals:
        raise v.fail(path, f"unknown signal {name!r}{suggest(name, signals)}; "
                           f"recorded: {', '.join(signals)}")
