"""``carlatune identify`` end to end on a Modbus drive: the served generic plant
(``carlatune serve pid-loop-sim``, its own process) and a drive behind pymodbus' own server
that carlatune did not make (tests/thirdparty_drive.py). Each identified model is within
15 % of the process the drive simulates, and the drive holds what it held before."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml
from click.testing import CliRunner

from carlatune.cli import main
from carlatune.identify.rules import apply_rule
from carlatune.process_model import parse_model
from tests import thirdparty_drive
from tests.served import journal, profile_copy, run, serving, summary
from tests.served_machine import _value, _words, operator
from tests.toy_plant import free_port

pytestmark = pytest.mark.slow
THIRDPARTY = Path(__file__).parent / "data" / "thirdparty"
#: pid-loop-sim's process
SIM = {"K": 2.0, "T1": 5.0, "T2": 1.0, "L": 0.5}
#: machine seconds per wall second: the experiment's 52 machine seconds in 26 s. A drive on
#: the wall clock of a loaded computer lags by tens of milliseconds, tenths of a machine
#: second at ten times real time, which a dead time of 0.5 s would show
TIME_SCALE = 2.0
#: what that lag can make of the dead time: a twentieth of a wall second, in machine seconds
LAG = 0.05 * TIME_SCALE


def _near(identified: dict[str, float], true: dict[str, float]) -> None:
    """Each identified parameter within 15 % of the true one; the dead time within 15 % and
    the drive's wall-clock lag (the dry-run tests of identification hold it to 15 %
    alone)."""
    assert set(identified) == set(true)
    for name, value in true.items():
        slack = 0.15 * value + (LAG if name == "L" else 0.0)
        assert abs(identified[name] - value) <= slack, (name, identified[name], value)


@pytest.mark.timeout(120)
def test_identify_the_served_generic_plant_through_the_modbus_template(tmp_path: Path
                                                                        ) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    profile = profile_copy("pid-loop", tmp_path, url=url, time_scale=TIME_SCALE)
    data = yaml.safe_load(profile.read_text())
    # its 2 machine seconds are 0.5 s of wall time, which a loaded computer can miss
    del data["safety"]["watchdog"]
    profile.write_text(yaml.safe_dump(data, sort_keys=False))
    with serving("pid-loop-sim", "--modbus", url, "--time-scale", str(TIME_SCALE),
                 "--seed", "3", log=tmp_path / "serve.log"):
        out = run("identify", str(profile), "--yes", "--json", "--out",
                  str(tmp_path / "id"))
    assert out.returncode == 0, out.stderr
    result = summary(out)
    assert result["kind"] == "sopdt"
    _near(result["parameters"], SIM)
    # the rule of the identified model, whose parameters the summary rounds (how near that
    # model is: the line above)
    want = apply_rule("simc", "sopdt", result["parameters"]).parallel()
    assert result["rules"]["simc"]["values"] == pytest.approx(want, rel=1e-3)
    lines = journal(tmp_path / "id")
    assert [r["kind"] for r in lines] == ["before", "baseline", "restore"]
    assert dict(lines[0]["values"]) == {"kp": 1.0, "ki": pytest.approx(0.1), "kd": 0.0,
                                        "sp": 50.0}
    assert lines[-1]["verified"] is True
    assert parse_model(result["model_file"]).kind == "sopdt"


#: holding registers of profiles/maps/pid-loop.modbus.yaml: the gains and the set-point
#: (float32 from 0), the mode (uint16 at 9) and the manual output (float32 at 10)
HOLDING, MODE, U_MANUAL = 0, 9, 10


def _drive_holds(url: str) -> dict[str, float]:
    """What the served drive holds, read with a plain pymodbus client, as its operator
    would."""
    with operator(url) as c:
        r = c.read_holding_registers(HOLDING, count=12, device_id=1)
        assert not r.isError()
        words = list(r.registers)
    floats = {name: round(_value(words[2 * i:2 * i + 2]), 5)
              for i, name in enumerate(("kp", "ki", "kd", "sp"))}
    return {**floats, "mode": float(words[MODE]),
            "u_manual": round(_value(words[U_MANUAL:U_MANUAL + 2]), 5)}


@pytest.mark.timeout(120)
def test_a_bump_identifies_the_served_generic_plant_and_puts_its_mode_back(
        tmp_path: Path) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    profile = profile_copy("pid-loop", tmp_path, url=url, time_scale=TIME_SCALE)
    data = yaml.safe_load(profile.read_text())
    del data["safety"]["watchdog"]  # as above
    profile.write_text(yaml.safe_dump(data, sort_keys=False))
    with serving("pid-loop-sim", "--modbus", url, "--time-scale", str(TIME_SCALE),
                 "--seed", "3", log=tmp_path / "serve.log"):
        # a manual output that is not the output the drive holds (25 %): the bump starts
        # from the latter, and the former is what is put back
        with operator(url) as c:
            assert not c.write_registers(U_MANUAL, _words(30.0), device_id=1).isError()
        before = _drive_holds(url)
        out = run("identify", str(profile), "--bump", "--yes", "--json", "--out",
                  str(tmp_path / "id"))
        after = _drive_holds(url)
    assert out.returncode == 0, out.stderr
    assert before == {"kp": 1.0, "ki": 0.1, "kd": 0.0, "sp": 50.0, "mode": 0.0,
                      "u_manual": 30.0}
    assert after == before
    result = summary(out)
    assert result["kind"] == "sopdt"
    _near(result["parameters"], SIM)
    assert result["held"]["u"] == pytest.approx(25.0, abs=0.3)
    lines = journal(tmp_path / "id")
    assert [r["kind"] for r in lines] == ["before", "baseline", "restore"]
    assert lines[-1]["verified"] is True


def _tank(tmp_path: Path, port: int, time_scale: float) -> Path:
    data: dict[str, Any] = yaml.safe_load((THIRDPARTY / "tank.yaml").read_text())
    data["driver"]["modbus"].update(url=f"tcp://127.0.0.1:{port}", time_scale=time_scale)
    shutil.copy(THIRDPARTY / "tank.modbus.yaml", tmp_path / "tank.modbus.yaml")
    path = tmp_path / "tank.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.timeout(120)
def test_identify_a_third_party_drive(tmp_path: Path) -> None:
    port = free_port()
    profile = _tank(tmp_path, port, TIME_SCALE)
    with thirdparty_drive.running(port, time_scale=TIME_SCALE) as drive:
        before = drive.holding()
        r = CliRunner().invoke(main, ["identify", str(profile), "--yes", "--json",
                                      "--duration", "40", "--out", str(tmp_path / "id")])
        after = drive.holding()
    assert r.exit_code == 0, r.stderr
    result = json.loads(r.stdout.splitlines()[-1])
    loop = thirdparty_drive.Loop()
    true = {"K": loop.gain, "T": loop.time_constant, "L": loop.dead_time}
    assert result["kind"] == "fopdt"
    _near(result["parameters"], true)
    # the step: the profile's first (to 60 %) from the operator's 45 %, on the operator's
    # gains, which the drive holds again afterwards, with its set-point
    assert result["step"] == pytest.approx(15.0)
    assert {k: result["held"][k] for k in ("kp", "ki", "kd")} == pytest.approx(
        {k: thirdparty_drive.OPERATOR[k] for k in ("kp", "ki", "kd")})
    assert after == before
    lines = journal(tmp_path / "id")
    assert [x["kind"] for x in lines] == ["before", "baseline", "restore"]


@pytest.mark.timeout(180)
def test_identify_then_tune_from_the_rule_on_a_third_party_drive(tmp_path: Path) -> None:
    """The commissioning sequence on the drive: identify, then tune from the best
    predicted rule's gains; the drive ends on what it held before either."""
    port = free_port()
    profile = _tank(tmp_path, port, TIME_SCALE)
    with thirdparty_drive.running(port, time_scale=TIME_SCALE) as drive:
        before = drive.holding()
        r = CliRunner().invoke(main, ["identify", str(profile), "--yes", "--duration", "40",
                                      "--out", str(tmp_path / "model.yaml")])
        assert r.exit_code == 0, r.stderr
        r = CliRunner().invoke(main, ["run", str(profile), "--yes", "--json", "--quiet",
                                      "--start", str(tmp_path / "model.yaml"),
                                      "--trials", "2", "--out", str(tmp_path / "run")])
        after = drive.holding()
    assert r.exit_code == 0, r.stderr
    assert "the search starts from the " in r.stderr
    meta = json.loads((tmp_path / "run" / "meta.json").read_text())
    assert meta["start"]["rule"] in ("simc", "lambda", "amigo-pi", "amigo-pid")
    lines = journal(tmp_path / "run")
    assert lines[1]["kind"] == "baseline"
    assert lines[1]["candidate"] == {"kp": 1.0, "ki": 0.1, "kd": 0.0}   # the profile's
    assert lines[-1]["written"] == dict(lines[0]["values"])            # the drive's
    assert after == before
