"""Where the search starts: ``run``/``dry-run --start FILE [--start-rule RULE]``.

The learner's starting point (its ``baseline`` hint, where ``carla-budget`` puts its
warm-start bell) becomes the gains of ``FILE``: a model file (``carlatune identify``'s, or
one written by hand in the format of ``dry-run --model``), whose rules are applied for the
profile being tuned (its parameters, clipped to its bounds, each predicted on its trial;
``--start-rule`` picks one, else the best predicted), or a gains file (a yaml export). The
baseline trial still measures the profile's baseline, and what a run puts back on every
way out is still what it read from the machine before its first write. The start values
are measured too, in a start trial right after the baseline (:mod:`carlatune.tuner`), and
the gains file recommends them when the search does not beat them
(:mod:`carlatune.recommendation`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from carlatune.errors import UsageError
from carlatune.profile.model import Profile


def start_from(path: Path, profile: Profile, rule: str | None = None
               ) -> tuple[dict[str, float], dict[str, Any]]:
    """The starting values for ``profile`` from ``path``, and what meta.json records of
    them (``values``, the file, the rule and its predicted reward)."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise UsageError(f"--start {str(path)!r}: cannot read it: {err.strerror}") from None
    except yaml.YAMLError as err:
        raise UsageError(f"--start {str(path)!r}: not valid YAML: {err}") from None
    if isinstance(data, Mapping) and "kind" in data:
        return _from_model(path, profile, rule)
    if isinstance(data, Mapping) and "parameters" in data:
        if rule is not None:
            raise UsageError(f"--start-rule {rule}: {path} is a gains file, not a model: "
                             "its values are the start")
        from carlatune.export import read_baseline

        values = read_baseline(path, profile)
        return values, {"file": str(path), "gains": True, "values": values}
    raise UsageError(f"--start {str(path)!r}: neither a model file (kind: fopdt, K: ..., "
                     "as `carlatune identify` writes) nor a gains file (parameters: ..., "
                     "as `carlatune export` writes)")


def _from_model(path: Path, profile: Profile, rule: str | None
                ) -> tuple[dict[str, float], dict[str, Any]]:
    from carlatune.identify.predict import best_rule, rule_results
    from carlatune.process_model import parse_model

    model = parse_model(str(path))
    results = rule_results(profile, model)
    try:
        chosen = best_rule(results, rule)
    except ValueError as err:
        raise UsageError(f"--start {path}: {err}") from None
    pred = chosen.prediction
    record: dict[str, Any] = {
        "file": str(path), "model": {"kind": model.kind, **model.parameters},
        "rule": chosen.rule, "asked": rule or "best predicted",
        "predicted": None if pred is None else pred.reward,
        "clipped": {n: list(v) for n, v in chosen.clipped.items()},
        "values": dict(chosen.candidate)}
    return dict(chosen.candidate), record


def takes_a_start(profile: Profile) -> bool:
    """Whether the profile's learner starts where it is told: it takes the loop's
    ``baseline`` hint and warm-starts there (``warm_start``, not switched off)."""
    from carlatune.learners.registry import learner_class

    cls = learner_class(profile.learner.type)
    options = getattr(cls, "OPTIONS", {})
    return (bool(getattr(cls, "uses_hints", False)) and "warm_start" in options
            and profile.learner.options.get("warm_start", True) is not False)
