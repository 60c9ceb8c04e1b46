"""``carlatune dry-run PROFILE --model SPEC``: a profile written for a real drive rehearsed
against the process plant, under the profile's own channel names."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml
from carlatune.drivers.sim.driver import SimDriver
from carlatune.drivers.sim.process import Process
from click.testing import CliRunner

from carlatune.cli import main
from carlatune.errors import UsageError
from carlatune.journal import read_journal
from carlatune.process_model import parse_model, plant_config
from carlatune.profile import load_profile
from carlatune.session import DRY_RUN, RUN, execute, execute_resume, plan, plan_resume
from carlatune.trial import run_trial, written_values
from tests.clihelp import carlatune

TANK = Path(__file__).parent / "data" / "thirdparty" / "tank.yaml"
SOPDT = "sopdt:K=2,T1=5,T2=1,L=0.5"


def invoke(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.stdout, r.stderr


def _strip(run: Path) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in ("started", "ended")}
            for r in read_journal(run / "journal.jsonl")]


def test_the_tank_profile_rehearsed_against_a_sopdt_model(tmp_path: Path) -> None:
    out = tmp_path / "run"
    code, stdout, err = invoke("dry-run", str(TANK), "--model", SOPDT, "--quiet",
                               "--out", str(out))
    assert code == 0, err
    assert "dry run on a simulated plant" in stdout
    meta = json.loads((out / "meta.json").read_text())
    model = meta["model"]
    assert model["given"] == SOPDT and model["kind"] == "sopdt"
    options = model["sim"]["options"]
    assert model["sim"]["plant"] == "process"
    assert {k: options[k] for k in ("model", "K", "T1", "T2", "L")} == {
        "model": "sopdt", "K": 2.0, "T1": 5.0, "T2": 1.0, "L": 0.5}
    # the tank's own channel names, recognized from the profile
    assert options["channels"] == {"kp": "kp", "ki": "ki", "kd": "kd", "sp": "sp",
                                   "pv": "pv", "u": "u"}
    records = read_journal(out / "journal.jsonl")
    kinds = [r["kind"] for r in records]
    assert kinds == ["before", "baseline", *["learn"] * 10, "verify", "restore"]
    # the drive's settings before the run: the baselines and the operating point the
    # excitation returns to, read back from the simulated drive and put back at the end
    assert dict(records[0]["values"]) == {"kp": 1.0, "ki": 0.1, "kd": 0.0, "sp": 50.0}
    assert records[-1]["status"] == "ok" and records[-1]["verified"] is True

    # the trials ran on the process plant: the baseline trial again, on a plant built
    # from what meta.json recorded, measures the same
    profile = load_profile(TANK)
    driver = SimDriver(Process(**options), seed=meta["plant_seed"])
    with driver:
        again = run_trial(driver, profile, written_values(profile, profile.baseline))
    assert again.metrics == pytest.approx(records[1]["metrics"], rel=1e-9)
    # and tuning helped: the verified gains track better than the baseline
    verify = records[-2]
    assert verify["kind"] == "verify"
    assert verify["metrics"]["iae(pv)"] < records[1]["metrics"]["iae(pv)"]


@pytest.mark.parametrize(("spec", "line"), [
    ("sopdt:K=2,T1=5,L=0.5", "--model 'sopdt:K=2,T1=5,L=0.5': sopdt needs T2 (second time "
                             "constant, s)"),
    ("fopdt:K=2,T=5,L=0.5,nosie=0.1", "--model 'fopdt:K=2,T=5,L=0.5,nosie=0.1': nosie: "
                                      "unknown key (did you mean 'noise'?)"),
    ("fopdt:K=two,T=5,L=0.5", "--model 'fopdt:K=two,T=5,L=0.5': K: 'two' is not a number"),
    ("fopdt:K=2,T=0,L=0.5", "--model 'fopdt:K=2,T=0,L=0.5': T must be > 0, got 0.0"),
    ("foptd:K=2,T=5,L=0.5", "--model 'foptd:K=2,T=5,L=0.5': kind: unknown model 'foptd' "
                            "(did you mean 'fopdt'?)"),
    ("integrating:K=0.1,L=1,form=pi", "--model 'integrating:K=0.1,L=1,form=pi': form: 'pi' "
                                      "is none of parallel, ideal, series"),
])
def test_a_bad_spec_is_one_line_naming_the_key_and_exit_2(spec: str, line: str,
                                                         tmp_path: Path) -> None:
    r = carlatune("dry-run", str(TANK), "--model", spec, "--out", str(tmp_path / "run"))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert r.stderr.startswith(f"carlatune: error: {line}")
    assert not (tmp_path / "run").exists()


def test_a_model_file_is_read_and_its_errors_name_the_line(tmp_path: Path) -> None:
    good = tmp_path / "model.yaml"
    good.write_text("kind: integrating\nK: 0.05\nL: 1.0\nnoise: 0.05\nform: ideal\n")
    model = parse_model(str(good))
    assert (model.kind, model.parameters) == ("integrating", {"K": 0.05, "L": 1.0})
    assert model.options == {"noise": 0.05, "form": "ideal"}
    bad = tmp_path / "bad.yaml"
    bad.write_text("kind: fopdt\nK: 2\nT: -5\nL: 1\n")
    with pytest.raises(UsageError, match=rf"^{bad}:3: T must be > 0, got -5\.0$"):
        parse_model(str(bad))
    bad.write_text("kind: fopdt\nK: 2\nT: 5\nL: soon\n")
    with pytest.raises(UsageError, match=rf"^{bad}:4: L: must be a number, got 'soon'$"):
        parse_model(str(bad))
    with pytest.raises(UsageError, match="no such model file"):
        parse_model(str(tmp_path / "missing.yaml"))


def _renamed_tank(directory: Path) -> Path:
    """The tank profile and its register map as a drive with other register names would
    have them (a dry run checks the map as a run would)."""
    names = {"kp": "P_GAIN", "ki": "I_GAIN", "sp": "LVL_SP", "pv": "LVL"}
    device = yaml.safe_load((TANK.parent / "tank.modbus.yaml").read_text())
    device["channels"] = {names.get(k, k): v for k, v in device["channels"].items()}
    (directory / "tank.modbus.yaml").write_text(yaml.safe_dump(device, sort_keys=False))
    data = yaml.safe_load(TANK.read_text())
    data["parameters"] = {"gain": {**data["parameters"]["kp"], "write": "P_GAIN"},
                          "reset_rate": {**data["parameters"]["ki"], "write": "I_GAIN"}}
    data["signals"] = {"level": {"read": "LVL", "low": 0.0, "high": 95.0},
                       "setpoint": {"read": "LVL_SP"}}
    data["trial"]["excitation"] = [{"at": 1.0, "write": {"LVL_SP": 60.0}},
                                   {"at": 10.0, "write": {"LVL_SP": 50.0}}]
    data["reward"]["terms"] = [{"metric": "iae", "signal": "level", "reference": "setpoint",
                                "weight": -1.0}]
    path = directory / "renamed.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_channels_the_profile_names_otherwise_are_named_by_the_model(tmp_path: Path) -> None:
    profile = _renamed_tank(tmp_path)
    # the gain the profile calls 'gain' is no role the plant knows: one line names it
    code, _, err = invoke("dry-run", str(profile), "--model", "fopdt:K=2,T=5,L=0.5",
                          "--out", str(tmp_path / "refused"))
    assert code == 2
    assert "parameters.gain.write: --model: channel 'P_GAIN' is none of the process " \
           "plant's inputs" in err and "channels.ROLE=P_GAIN" in err
    assert not (tmp_path / "refused").exists()
    # named in the model file, the rest recognized: the stepped channel is the set-point,
    # the signal the error is scored on pv
    model = tmp_path / "model.yaml"
    model.write_text("kind: fopdt\nK: 2.0\nT: 5.0\nL: 0.5\n"
                     "channels: {kp: P_GAIN, ki: I_GAIN}\n")
    roles = plant_config(parse_model(str(model)), load_profile(profile))["options"]["channels"]
    assert roles == {"kp": "P_GAIN", "ki": "I_GAIN", "sp": "LVL_SP", "pv": "LVL"}
    out = tmp_path / "run"
    code, _, err = invoke("dry-run", str(profile), "--model", str(model), "--trials", "3",
                          "--quiet", "--out", str(out))
    assert code == 0, err
    records = read_journal(out / "journal.jsonl")
    assert dict(records[0]["values"]) == {"P_GAIN": 1.0, "I_GAIN": 0.1, "LVL_SP": 50.0}
    assert all(r["status"] == "ok" for r in records[1:])


def test_a_profile_with_a_start_edge_is_refused_by_name() -> None:
    code, _, err = invoke("dry-run", "fopdt-pid", "--model", "fopdt:K=1,T=10,L=2")
    assert code == 2
    assert "trial.start: --model: the process plant runs its own loop" in err


def test_only_a_dry_run_simulates_a_model(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="only a dry run"):
        plan(TANK, mode=RUN, model=SOPDT, out=tmp_path / "run")


def test_resume_rebuilds_the_plant_meta_json_records(tmp_path: Path) -> None:
    model = tmp_path / "model.yaml"
    model.write_text("kind: sopdt\nK: 2.0\nT1: 5.0\nT2: 1.0\nL: 0.5\nnoise: 0.1\n")
    whole = plan(TANK, mode=DRY_RUN, trials=6, seed=3, out=tmp_path / "whole",
                 model=str(model))
    execute(whole)
    # killed after the second learning trial, no checkpoint kept; the model file is gone
    cut = tmp_path / "cut"
    shutil.copytree(tmp_path / "whole", cut, ignore=shutil.ignore_patterns("lock"))
    lines = (cut / "journal.jsonl").read_text().splitlines(keepends=True)
    (cut / "journal.jsonl").write_text("".join(lines[:4]))
    (cut / "checkpoint.json").unlink()
    (cut / "gains.yaml").unlink()
    model.unlink()
    resumed = plan_resume(cut)
    assert isinstance(resumed.driver, SimDriver)
    plant = resumed.driver.plant
    assert isinstance(plant, Process) and plant.model == "sopdt" and plant.noise == 0.1
    execute_resume(resumed)
    assert _strip(cut) == _strip(tmp_path / "whole")
