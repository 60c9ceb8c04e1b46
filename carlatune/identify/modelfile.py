"""The model file ``carlatune identify`` writes: the format ``dry-run --model FILE`` reads
(:mod:`carlatune.process_model`), with what the identification found beside it::

    kind: sopdt                 # the model chosen, its parameters
    K: 2.01
    T1: 5.05
    T2: 0.97
    L: 0.51
    noise: 0.05                 # the plant's options: the noise the record showed, the
    setpoint: 50.0              # operating point and the output that held it
    bias: 25.0
    fit:                        # read by no plant: the fit and the experiment
      standard_errors: {K: 0.005, ...}
      rms: 0.051
      error_of_step: 0.0051
      ...
    rules:                      # each rule's gains, in the profile's parameters
      simc: {kp: 3.1, ki: 0.61, kd: 2.4, predicted: {reward: -77.6, ...}, clipped: {...}}
      ...
    best_rule: simc             # the rule of highest predicted reward

``rules`` and ``best_rule`` are for the profile the model was identified with;
``run --start FILE`` recomputes them for the profile it tunes.
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from carlatune.process_model import ProcessModel, parse_model
from carlatune.rundir import atomic_write

if TYPE_CHECKING:
    from carlatune.experiment import Outcome, Plan
    from carlatune.identify.fit import Identification
    from carlatune.identify.predict import RuleResult
    from carlatune.identify.record import Record

#: significant digits the file keeps of a number
DIGITS = 5


def _n(x: float) -> float:
    return float(f"{x:.{DIGITS}g}")


def model_of(found: Identification, p: Plan, record: Record, held_sp: float | None
             ) -> ProcessModel:
    """The chosen fit as a process model under the profile's channels: the noise the
    record showed, its operating point (the set-point the drive held, where its loop
    rests; without one, the level pv rested at before the bump) and the output that held
    it there."""
    fit = found.best
    setpoint = float(held_sp) if held_sp is not None else fit.parameters["pv0"]
    bias = fit.u0
    options: dict[str, Any] = {"noise": _n(fit.noise), "setpoint": _n(setpoint),
                               "bias": _n(bias)}
    channels = {r: c for r, c in p.roles.items() if r != c}
    return ProcessModel(fit.kind, {k: _n(v) for k, v in fit.process.items()}, options,
                        channels, given="identify")


def rule_entry(r: RuleResult) -> dict[str, Any]:
    entry: dict[str, Any] = {k: _n(v) for k, v in r.candidate.items()}
    g = r.gains
    entry["rule"] = {"Kc": _n(g.Kc), "Ti": _n(g.Ti) if g.Ti != float("inf") else None,
                     "Td": _n(g.Td), "form": g.form, **({"note": g.note} if g.note else {})}
    if r.clipped:
        entry["clipped"] = {n: {"rule": _n(a), "bound": _n(b)} for n, (a, b) in
                            r.clipped.items()}
    pred = r.prediction
    if pred is not None:
        entry["predicted"] = {"status": pred.status,
                              "reward": None if pred.reward is None else _n(pred.reward),
                              **{k: _n(v) for k, v in pred.metrics.items()},
                              **({"error": pred.error} if pred.error else {})}
    return entry


def document(outcome: Outcome, p: Plan) -> dict[str, Any]:
    from carlatune.identify.predict import best_rule

    assert outcome.identification is not None and outcome.model is not None
    found, model = outcome.identification, outcome.model
    fit = found.best
    doc: dict[str, Any] = {"kind": model.kind, **model.parameters, **model.options}
    if model.channels:
        doc["channels"] = dict(model.channels)
    doc["fit"] = {
        "standard_errors": {k: _n(fit.errors[k]) for k in fit.process},
        "rms": _n(fit.rms), "error_of_step": _n(fit.fraction), "samples": fit.samples,
        "compared": {k: {"bic": round(f.bic, 1), "rms": _n(f.rms)}
                     for k, f in found.fits.items()},
        "chosen_by": "least BIC",
        "experiment": {"profile": p.profile.name, "mode": p.mode, **_excitation(outcome, p),
                       "at": p.at, "duration": p.duration,
                       "sample_rate": p.profile.trial.sample_rate,
                       "gains": {q.name: _n(outcome.held.get(q.write, q.baseline))
                                 for q in p.profile.parameters.values() if q.write},
                       "record": str(p.run_path)},
        "identified": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
    doc["rules"] = {r.rule: rule_entry(r) for r in outcome.rules}
    try:
        doc["best_rule"] = best_rule(outcome.rules).rule
    except ValueError:
        doc["best_rule"] = None
    return doc


def _excitation(outcome: Outcome, p: Plan) -> dict[str, Any]:
    """What excited the loop: the set-point step, or the bump of the output held."""
    held = outcome.held
    if p.bump is not None:
        b = p.bump
        return {"kind": "bump", "mode_channel": b.mode, "manual": b.manual,
                "output": b.output, "from": _n(held[p.u]), "to": _n(held[p.u] + b.size),
                "held": {b.mode: _n(held[b.mode]), b.output: _n(held[b.output])}}
    return {"kind": "step", "set_point": p.sp, "from": _n(held[p.sp]),
            "to": _n(held[p.sp] + (outcome.record.step or 0.0))}


def write_model(path: Path, outcome: Outcome, p: Plan) -> None:
    """Write the model file and check that ``dry-run --model`` reads it back."""
    text = ("# identified by `carlatune identify`: rehearse with `carlatune dry-run "
            f"PROFILE --model {path.name}`\n"
            + yaml.safe_dump(document(outcome, p), sort_keys=False))
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, text)
    parse_model(str(path))
