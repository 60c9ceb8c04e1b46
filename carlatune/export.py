"""The tuned-gains file of a run, in yaml, json, csv or IEC 61131-3 Structured Text.

Everything comes from the run directory (profile copy, meta, journal, checkpoint), so a
run can be exported at any time, also after a crash. The recommended values are those of
the verification trial when the run got that far, else the learner's last recommendation.
The yaml form can be fed back as ``--baseline`` of a later run.

A verification trial that does not score better than every other trial of fixed values
(the baseline trial, and the start trial of a run given ``--start``) makes the file
recommend the better of those (``run.recommends: baseline`` or ``start``,
``run.recommendation`` says why, with the scores: :mod:`carlatune.recommendation`); the
tuned values stay in ``parameters.<n>.tuned`` and ``measured.recommended`` (the
verification trial), the start values in ``parameters.<n>.start`` and ``measured.start``
(the start trial).

The format stays version 1 (:data:`FORMAT_VERSION`) with ``start``: the new keys are
added ones, and every key keeps its meaning: ``parameters.<n>.value`` is what the file
recommends, whichever values those are, so a reader of version 1 that reads the values
(as ``--baseline`` does) reads the right ones; one that knew only ``tuned`` and
``baseline`` as ``run.recommends`` would misname the start values tuned, never write
other values. ``writes`` holds every channel value the recommended values write to
the machine (the parameters' own channels and the derived values), which is what
``carlatune apply`` writes.

Every form states the run's state (:data:`STATES`): ``run.state`` in yaml and json (with a
comment line in yaml when not verified), a ``run_state`` column in csv, and the header
comment in Structured Text, so that values from an unfinished or unverified run are never
taken for measured ones.
"""

from __future__ import annotations

import csv
import io
import json
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from carlatune import __version__
from carlatune.errors import UsageError
from carlatune.journal import Kind, RestoreRecord, Status, TrialRecord, read_run_journal
from carlatune.profile import Profile, parse_profile, profile_hash
from carlatune.recommendation import BASELINE, START, TUNED, choose, recommended_values
from carlatune.rundir import RunDir, start_values
from carlatune.yamlload import read_yaml

FORMATS = ("yaml", "json", "csv", "st")
FORMAT_VERSION = 1

VERIFIED, NOT_VERIFIED, UNFINISHED = "verified", "not verified", "unfinished"
#: a run's state -> what it says of the exported values
STATES: dict[str, str] = {
    VERIFIED: "the recommended values were measured in the run's verification trial",
    NOT_VERIFIED: "the run ended without a verification trial (stop.verify: false): the "
                  "values are the learner's recommendation, never measured on their own",
    UNFINISHED: "the run stopped before its end (interrupted, or it crashed): the values are "
                "the learner's last recommendation, not verified; carlatune resume "
                "continues it",
}


def run_profile(run: RunDir) -> Profile:
    return parse_profile(run.profile_text(), source=run.path / "profile.yaml")


def gains(run: RunDir) -> dict[str, Any]:
    """The export as plain data."""
    profile = run_profile(run)
    meta = run.meta()
    records = read_run_journal(run.journal_path, started=start_values(meta) is not None)
    trials = [r for r in records if isinstance(r, TrialRecord)]
    learn = [r for r in trials if r.kind == Kind.LEARN]
    ckpt = run.read_json("checkpoint.json") or {}
    verify = [r for r in trials if r.kind == Kind.VERIFY]
    if verify:
        recommended = verify[-1].candidate
    elif "recommended" in ckpt:
        recommended = ckpt["recommended"]
    else:
        raise UsageError(f"{run.path}: no trial completed yet, nothing to export")
    baseline = meta.get("baseline") or profile.baseline
    measured = [(r.measured_reward, r) for r in learn if r.measured_reward is not None]
    best = max(measured, key=lambda m: m[0])[1] if measured else None

    def trial_summary(r: TrialRecord | None) -> dict[str, Any] | None:
        if r is None:
            return None
        return {"trial": r.trial, "reward": r.measured_reward, "status": r.status.value,
                "values": r.candidate, "metrics": r.metrics}

    base_rec = next((r for r in trials if r.kind == Kind.BASELINE), None)
    start_rec = next((r for r in trials if r.kind == Kind.START), None)
    tuned = {name: float(recommended[name]) for name in profile.parameters}
    choice = choose(verify[-1].measured_reward if verify else None,
                    base_rec.measured_reward if base_rec else None,
                    start_rec.measured_reward if start_rec else None,
                    verified=bool(verify), has_baseline=base_rec is not None,
                    started=start_rec is not None)
    recommends = choice.recommends
    start = ({name: float(start_rec.candidate[name]) for name in profile.parameters}
             if start_rec is not None else None)
    values = recommended_values(
        recommends, tuned, {name: float(baseline[name]) for name in profile.parameters},
        start)
    restore = [r for r in records if isinstance(r, RestoreRecord)]
    writes = written(profile, values, baseline)
    state = run_state(profile, int(meta.get("trials", 0)), len(learn), bool(verify),
                      bool(restore), ckpt.get("convergence"))
    return {
        "carlatune_gains": FORMAT_VERSION,
        "profile": {"name": profile.name, "machine": profile.machine,
                    "hash": profile_hash(profile), "source": meta.get("profile_source", "")},
        "tool": {"name": "carlatune", "version": __version__},
        "date": records[-1].ended if records else "",
        "run": {"dir": str(run.path), "mode": meta.get("mode", ""), "seed": meta.get("seed"),
                "trials": len(learn), "failed": sum(1 for r in learn if r.status != Status.OK),
                "learner": profile.learner.type,
                "convergence": ckpt.get("convergence"),
                "state": state, "finished": state != UNFINISHED,
                "restored": bool(restore) and restore[-1].status == Status.OK,
                "recommends": recommends, "recommendation": choice.text},
        "parameters": {
            name: {"value": values[name], "unit": p.unit,
                   "baseline": float(baseline[name]), "tuned": tuned[name],
                   **({"start": start[name]} if start is not None else {}),
                   "low": p.low, "high": p.high}
            for name, p in profile.parameters.items()},
        "writes": writes,
        "measured": {"recommended": trial_summary(verify[-1] if verify else None),
                     "best_trial": trial_summary(best),
                     "baseline": trial_summary(base_rec),
                     # the start trial (null: the run was given no start, or is of a
                     # version that did not measure it)
                     "start": trial_summary(start_rec)},
    }


def written(profile: Profile, values: Mapping[str, float],
            baseline: Mapping[str, float]) -> dict[str, dict[str, Any]]:
    """channel -> what the recommended ``values`` write to it (a parameter's own channel or
    a derived value), the baseline's value, the profile key it comes from, and for a
    parameter's channel its unit and bounds (a derived value's are the driver's to know)."""
    from carlatune.trial import written_values

    now, then = written_values(profile, values), written_values(profile, baseline)
    source: dict[str, dict[str, Any]] = {}
    for p in profile.parameters.values():
        if p.write is not None:
            source[p.write] = {"from": f"parameters.{p.name}", "unit": p.unit,
                               "low": p.low, "high": p.high}
    for d in profile.derived.values():
        for output, channel in d.writes.items():
            source[channel] = {"from": f"derived.{d.name}.{output} ({d.using})"}
    return {c: {"value": v, "baseline": then[c], **source[c]} for c, v in now.items()}


def run_state(profile: Profile, budget: int, learned: int, verified: bool, ended: bool,
              convergence: float | None) -> str:
    """:data:`VERIFIED`, :data:`NOT_VERIFIED` or :data:`UNFINISHED`. A run has ended when
    it put the machine's values back (its restore line) after its last learning trial: the
    budget reached, or the learner's convergence at the profile's ``stop.convergence``; a
    run that was to verify and did not is unfinished (resume runs the verification)."""
    if verified:
        return VERIFIED
    stop = profile.stop.convergence
    converged = stop is not None and convergence is not None and convergence >= stop
    if ended and (learned >= budget or converged) and not profile.stop.verify:
        return NOT_VERIFIED
    return UNFINISHED


def render(data: Mapping[str, Any], fmt: str) -> str:
    state = data["run"]["state"]
    if fmt == "yaml":
        note = "" if state == VERIFIED else f"# run {state}: {STATES[state]}\n"
        if data["run"].get("recommends") in (BASELINE, START):
            note += f"# recommends {data['run']['recommendation']}\n"
        return ("# carlatune tuned gains; feed back with --baseline\n" + note
                + yaml.safe_dump(dict(data), sort_keys=False, default_flow_style=False))
    if fmt == "json":
        return json.dumps(data, indent=2) + "\n"
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        # a parameter's row, then a row per written channel (``row``: parameter or write;
        # the first column names the channel then); ``recommends`` says whose values
        # ``value`` holds (tuned, start or baseline), last so that the columns before it
        # keep their places
        recommends = data["run"].get("recommends", TUNED)
        w.writerow(["parameter", "value", "unit", "baseline", "low", "high", "run_state",
                    "row", "recommends"])
        for name, p in data["parameters"].items():
            w.writerow([name, repr(p["value"]), p["unit"], repr(p["baseline"]), p["low"],
                        p["high"], state, "parameter", recommends])
        for channel, x in data.get("writes", {}).items():
            w.writerow([channel, repr(x["value"]), x.get("unit", ""), repr(x["baseline"]),
                        x.get("low", ""), x.get("high", ""), state, "write", recommends])
        return buf.getvalue()
    if fmt == "st":
        return _structured_text(data)
    raise UsageError(f"unknown format {fmt!r}; one of {', '.join(FORMATS)}")


def st_identifier(*parts: str) -> str:
    """An IEC 61131-3 identifier: letters, digits, single underscores, no leading digit."""
    name = re.sub(r"[^A-Za-z0-9]+", "_", "_".join(parts)).strip("_").upper()
    name = re.sub(r"_+", "_", name)
    return name if name and not name[0].isdigit() else f"P_{name}"


def _st_real(value: float) -> str:
    text = repr(float(value))
    return text if ("." in text or "e" in text) else text + ".0"


def _st_comment(text: str) -> str:
    return text.replace("(*", "( *").replace("*)", "* )")


def _structured_text(data: Mapping[str, Any]) -> str:
    prof, run = data["profile"], data["run"]
    lines = [f"(* {_st_comment('carlatune ' + data['tool']['version'])}: tuned gains of "
             f"profile {_st_comment(prof['name'])} (hash {prof['hash']}), "
             f"{run['trials']} trials, run {run['state']}, "
             f"{_st_comment(str(data['date']))} *)"]
    if run["state"] != VERIFIED:
        lines.append(f"(* {_st_comment(STATES[run['state']])} *)")
    if run.get("recommends") in (BASELINE, START):
        lines.append(f"(* recommends {_st_comment(run['recommendation'])} *)")
    lines.append("VAR_GLOBAL CONSTANT")
    for name, p in data["parameters"].items():
        ident = st_identifier(prof["name"], name)
        note = f"{p['unit']}; " if p["unit"] else ""
        lines.append(f"    {ident} : LREAL := {_st_real(p['value'])}; "
                     f"(* {_st_comment(note)}baseline {_st_real(p['baseline'])}, "
                     f"range {_st_real(p['low'])}..{_st_real(p['high'])} *)")
    for channel, x in data.get("writes", {}).items():
        # what goes into the controller: the parameters' channels and the derived values
        ident = st_identifier(prof["name"], "write", channel)
        lines.append(f"    {ident} : LREAL := {_st_real(x['value'])}; "
                     f"(* channel {_st_comment(channel)} <- {_st_comment(x['from'])}; "
                     f"baseline {_st_real(x['baseline'])} *)")
    lines.append("END_VAR")
    return "\n".join(lines) + "\n"


def export(run_path: Path, fmt: str = "yaml", out: Path | None = None) -> tuple[str, Path | None]:
    """Render the export; write it to ``out`` when given. Returns (text, path)."""
    if fmt not in FORMATS:
        raise UsageError(f"unknown format {fmt!r}; one of {', '.join(FORMATS)}")
    text = render(gains(RunDir.existing(run_path)), fmt)
    if out is not None:
        from carlatune.rundir import atomic_write

        atomic_write(out, text)
    return text, out


def read_baseline(path: Path, profile: Profile) -> dict[str, float]:
    """Baseline values from a gains file (the yaml export); every parameter must be there
    and inside its bounds."""
    data = read_yaml(path, "gains file").data
    params = data.get("parameters") if isinstance(data, dict) else None
    if not isinstance(params, dict):
        raise UsageError(f"{path}: not a carlatune gains file (no 'parameters')")
    out: dict[str, float] = {}
    for name, p in profile.parameters.items():
        entry = params.get(name)
        value = entry.get("value") if isinstance(entry, dict) else None
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise UsageError(f"{path}: parameters.{name}.value: missing or not a number")
        if not p.low <= value <= p.high:
            raise UsageError(f"{path}: parameters.{name}.value: {value:g} is outside the "
                             f"profile's bounds [{p.low:g}, {p.high:g}]")
        out[name] = float(value)
    return out
