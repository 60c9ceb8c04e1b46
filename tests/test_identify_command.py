"""``carlatune identify PROFILE --dry-run``: the experiment through the run's machinery on
a simulated plant, the model file that ``dry-run --model`` reads, and what is refused."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from click.testing import CliRunner

from carlatune.cli import main
from carlatune.identify.rules import apply_rule
from carlatune.journal import read_journal
from carlatune.process_model import parse_model

#: pid-loop-sim, the plant of `carlatune dry-run pid-loop`
SIM = {"K": 2.0, "T1": 5.0, "T2": 1.0, "L": 0.5}


def invoke(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.stdout, r.stderr


def identified(tmp_path: Path, *args: str) -> dict[str, Any]:
    code, out, err = invoke("identify", *args, "--dry-run", "--json",
                            "--out", str(tmp_path / "id"))
    assert code == 0, err
    result: dict[str, Any] = json.loads(out.splitlines()[-1])
    return result


def test_a_dry_run_identifies_the_templates_simulated_drive(tmp_path: Path) -> None:
    result = identified(tmp_path, "pid-loop")
    assert result["kind"] == "sopdt"
    assert result["parameters"] == pytest.approx(SIM, rel=0.15)
    # the experiment: the template's first step (50 -> 60 %, 10 %) on the drive's gains
    assert result["step"] == 10.0
    assert result["held"] == {"kp": 1.0, "ki": pytest.approx(0.1), "kd": 0.0, "sp": 50.0}
    want = apply_rule("simc", "sopdt", SIM).parallel()
    assert result["rules"]["simc"]["values"] == pytest.approx(want, rel=0.10)
    assert result["best_rule"] == "simc"
    assert result["restored"] is True
    # one trial through the run's loop: what the drive held read first, put back last
    lines = read_journal(tmp_path / "id" / "journal.jsonl")
    assert [r["kind"] for r in lines] == ["before", "baseline", "restore"]
    assert lines[1]["written"] == {"kp": 1.0, "ki": pytest.approx(0.1), "kd": 0.0}
    assert lines[-1]["written"] == dict(lines[0]["values"])
    meta = json.loads((tmp_path / "id" / "meta.json").read_text())
    assert meta["command"] == "identify"
    assert meta["experiment"]["to"] == 60.0


def test_the_model_file_is_what_dry_run_model_rehearses(tmp_path: Path) -> None:
    result = identified(tmp_path, "pid-loop")
    path = Path(result["model_file"])
    assert path == tmp_path / "id" / "model.yaml"
    model = parse_model(str(path))
    assert model.kind == "sopdt"
    assert model.parameters == pytest.approx(result["parameters"], rel=1e-4)
    # the loop at rest on its operating point, with the output that held it there
    assert model.options["setpoint"] == 50.0
    assert model.options["bias"] == pytest.approx(25.0, abs=0.1)
    data = yaml.safe_load(path.read_text())
    assert data["best_rule"] == "simc"
    assert set(data["rules"]) == {"simc", "lambda", "amigo-pi", "amigo-pid"}
    assert data["fit"]["standard_errors"]["L"] > 0
    code, _, err = invoke("dry-run", "pid-loop", "--model", str(path), "--trials", "2",
                          "--json", "--out", str(tmp_path / "rehearsal"))
    assert code == 0, err
    meta = json.loads((tmp_path / "rehearsal" / "meta.json").read_text())
    assert meta["model"]["kind"] == "sopdt"


def test_out_as_a_model_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, out, err = invoke("identify", "pid-loop", "--dry-run", "--out", "loop.yaml")
    assert code == 0, err
    assert parse_model(str(tmp_path / "loop.yaml")).kind == "sopdt"
    (record,) = (tmp_path / "runs").iterdir()
    assert record.name.startswith("pid-loop-identify-")
    assert "model file: loop.yaml" in out
    assert "rehearse: carlatune dry-run pid-loop --model loop.yaml" in out
    assert "best predicted: simc" in out


def test_a_step_by_size_against_a_given_model(tmp_path: Path) -> None:
    result = identified(tmp_path, "pid-loop", "--model", "fopdt:K=1.5,T=8,L=2,noise=0.05",
                        "--step", "-8", "--duration", "60")
    assert result["kind"] == "fopdt"
    assert result["step"] == -8.0
    assert result["parameters"] == pytest.approx({"K": 1.5, "T": 8.0, "L": 2.0}, rel=0.15)


def test_noise_larger_than_the_step_exits_2_with_no_model(tmp_path: Path) -> None:
    code, _, err = invoke("identify", "pid-loop", "--dry-run", "--out", str(tmp_path / "id"),
                          "--model", "fopdt:K=2,T=5,L=0.5,noise=2", "--step", "1")
    assert code == 2
    assert "is larger than the step's response" in err
    assert f"(the experiment's record: {tmp_path / 'id'})" in err
    assert not (tmp_path / "id" / "model.yaml").exists()
    # the experiment ran and was put back
    kinds = [r["kind"] for r in read_journal(tmp_path / "id" / "journal.jsonl")]
    assert kinds == ["before", "baseline", "restore"]


def test_a_saturated_output_exits_2_with_no_model(tmp_path: Path) -> None:
    # at rest the output is 50 / 0.8 = 62.5 %; 90 % needs 112.5 %
    code, _, err = invoke("identify", "pid-loop", "--dry-run", "--out", str(tmp_path / "id"),
                          "--model", "fopdt:K=0.8,T=5,L=0.5", "--step", "40")
    assert code == 2
    assert "controller output u sat at its high limit 100" in err
    assert not (tmp_path / "id" / "model.yaml").exists()


def test_a_profile_with_a_start_edge_is_refused() -> None:
    code, _, err = invoke("identify", "fopdt-pid", "--dry-run")
    assert code == 2
    assert "trial.start" in err and "identify steps the set-point" in err


def test_a_real_machine_without_a_terminal_is_refused_before_anything_opens(
        tmp_path: Path) -> None:
    code, _, err = invoke("identify", "pid-loop", "--out", str(tmp_path / "id"))
    assert code == 2
    assert "refusing to write to a machine without confirmation" in err
    assert "identify pid-loop: one experiment through the modbus driver" in err
    assert "at 2 s: sp = 60, held to the end" in err
    assert not (tmp_path / "id").exists()


def test_model_without_dry_run_is_refused() -> None:
    code, _, err = invoke("identify", "pid-loop", "--model", "fopdt:K=1,T=2,L=1")
    assert code == 2
    assert "--model: only a dry run" in err


def test_the_experiments_folder_is_not_a_run_to_resume_or_apply(tmp_path: Path) -> None:
    identified(tmp_path, "pid-loop")
    for command in (("resume",), ("apply", "--force")):
        code, _, err = invoke(*command, str(tmp_path / "id"), "--yes")
        assert code == 2
        assert "the record of an identification experiment" in err
