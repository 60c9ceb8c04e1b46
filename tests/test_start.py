"""``run``/``dry-run --start FILE [--start-rule RULE]``: the learner starts from a rule's
gains for a model (or a gains file's values), while the baseline trial still measures the
baseline and the run puts back what the machine held before it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from click.testing import CliRunner

from carlatune import session
from carlatune.cli import main
from carlatune.identify.rules import apply_rule
from carlatune.journal import read_journal
from carlatune.profile import load_profile

PARAMETERS = {"K": 2.0, "T1": 5.0, "T2": 1.0, "L": 0.5}
MODEL: dict[str, Any] = {"kind": "sopdt", **PARAMETERS}


def invoke(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.stdout, r.stderr


def model_file(tmp_path: Path, **extra: Any) -> Path:
    path = tmp_path / "model.yaml"
    path.write_text(yaml.safe_dump({**MODEL, **extra}))
    return path


def learner_start(run: Path) -> dict[str, float]:
    state = json.loads((run / "checkpoint.json").read_text())["learner"]
    start: dict[str, float] = state["hints"]["baseline"]
    return start


def test_the_search_starts_from_the_best_predicted_rule(tmp_path: Path) -> None:
    code, _, err = invoke("dry-run", "pid-loop", "--start", str(model_file(tmp_path)),
                          "--trials", "2", "--quiet", "--out", str(tmp_path / "run"))
    assert code == 0, err
    simc = apply_rule("simc", "sopdt", PARAMETERS).parallel()   # kp 3.125, ki 0.625, kd 2.5
    assert "the search starts from the simc rule's gains for the model in" in err
    meta = json.loads((tmp_path / "run" / "meta.json").read_text())
    assert meta["start"]["rule"] == "simc"
    assert meta["start"]["values"] == pytest.approx(simc)
    assert learner_start(tmp_path / "run") == pytest.approx(simc)
    lines = read_journal(tmp_path / "run" / "journal.jsonl")
    # the baseline trial measures the profile's baseline; the put-back is what the
    # drive held before the first write
    assert lines[1]["kind"] == "baseline"
    assert lines[1]["candidate"] == {"kp": 1.0, "ki": 0.1, "kd": 0.0}
    assert lines[-1]["kind"] == "restore"
    assert lines[-1]["written"] == dict(lines[0]["values"])


def test_a_named_rule_and_its_clipping(tmp_path: Path) -> None:
    # SIMC on a slow loop of small gain asks for more than the template's bounds
    path = model_file(tmp_path, kind="fopdt", K=0.5, T=20.0, L=1.0, T1=None, T2=None)
    data = {k: v for k, v in yaml.safe_load(path.read_text()).items() if v is not None}
    path.write_text(yaml.safe_dump(data))
    code, _, err = invoke("dry-run", "pid-loop", "--start", str(path), "--start-rule",
                          "simc", "--trials", "1", "--quiet", "--out", str(tmp_path / "run"))
    assert code == 0, err
    assert "kp clipped from 20 to 5" in err
    assert learner_start(tmp_path / "run") == pytest.approx({"kp": 5.0, "ki": 1.0,
                                                             "kd": 0.0})
    code, _, err = invoke("dry-run", "pid-loop", "--start", str(model_file(tmp_path)),
                          "--start-rule", "amigo", "--trials", "1", "--quiet", "--out",
                          str(tmp_path / "amigo"))
    assert code == 0, err
    meta = json.loads((tmp_path / "amigo" / "meta.json").read_text())
    assert meta["start"]["rule"] in ("amigo-pi", "amigo-pid")
    assert meta["start"]["asked"] == "amigo"


def test_a_gains_file_as_the_start(tmp_path: Path) -> None:
    code, _, err = invoke("dry-run", "pid-loop", "--trials", "1", "--quiet", "--out",
                          str(tmp_path / "first"))
    assert code == 0, err
    gains = tmp_path / "first" / "gains.yaml"
    tuned = {n: e["value"] for n, e in yaml.safe_load(gains.read_text())["parameters"].items()}
    code, _, err = invoke("dry-run", "pid-loop", "--start", str(gains), "--trials", "1",
                          "--quiet", "--out", str(tmp_path / "second"))
    assert code == 0, err
    assert learner_start(tmp_path / "second") == pytest.approx(tuned)
    code, _, err = invoke("dry-run", "pid-loop", "--start", str(gains), "--start-rule",
                          "simc", "--out", str(tmp_path / "third"))
    assert code == 2 and "is a gains file, not a model" in err


def test_resume_starts_the_learner_where_the_run_did(tmp_path: Path) -> None:
    p = session.plan("pid-loop", mode=session.DRY_RUN, trials=1, out=tmp_path / "run",
                     start_from=lambda profile: ({"kp": 2.0, "ki": 0.5, "kd": 1.0},
                                                 {"file": "x", "values": {"kp": 2.0,
                                                  "ki": 0.5, "kd": 1.0}}))
    session.execute(p)
    again = session.plan_resume(tmp_path / "run")
    assert again.learner.state_dict()["hints"]["baseline"] == {"kp": 2.0, "ki": 0.5,
                                                                 "kd": 1.0}


def test_refusals(tmp_path: Path) -> None:
    code, _, err = invoke("dry-run", "pid-loop", "--start-rule", "simc")
    assert code == 2 and "--start-rule simc: give the model file with --start" in err
    junk = tmp_path / "junk.yaml"
    junk.write_text("just: words\n")
    code, _, err = invoke("dry-run", "pid-loop", "--start", str(junk))
    assert code == 2 and "neither a model file" in err
    bad = model_file(tmp_path, K=-1.0)
    code, _, err = invoke("dry-run", "pid-loop", "--start", str(bad))
    assert code == 2 and "K must be > 0" in err
    # a learner that does not start where it is told
    profile = load_profile("pid-loop")
    data = yaml.safe_load(profile.text)
    data["learner"] = {"type": "carla"}
    data.pop("machine")
    # the simulated process has no manual mode for the template's output bump
    data.pop("identify")
    data["driver"] = {"sim": {"plant": "process", "options": {"model": "sopdt",
                                                              **PARAMETERS}}}
    path = tmp_path / "carla.yaml"
    path.write_text(yaml.safe_dump(data))
    code, _, err = invoke("dry-run", str(path), "--start", str(model_file(tmp_path)))
    assert code == 2 and "the learner 'carla' does not start where it is told" in err
