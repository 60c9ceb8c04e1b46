"""``carlatune identify PROFILE --bump``: the loop opened by the drive's manual mode and its
output bumped, on the simulated drive of the pid-loop template; what is written in which
order, what is put back, and what is refused before the first write."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest
import yaml
from click.testing import CliRunner

from carlatune.cli import main
from carlatune.errors import ProfileError
from carlatune.experiment import execute, plan
from carlatune.journal import read_journal
from carlatune.process_model import parse_model
from carlatune.session import DRY_RUN

ROOT = Path(__file__).resolve().parent.parent
#: pid-loop-sim, the plant of `carlatune dry-run pid-loop`
SIM = {"K": 2.0, "T1": 5.0, "T2": 1.0, "L": 0.5}
#: what pid-loop-sim's drive holds before anything is written: automatic, and the output
#: at rest (50 % / K) in its manual output
HELD = {"mode": 0.0, "u_manual": 25.0}


def invoke(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.stdout, r.stderr


def bumped(tmp_path: Path, *args: str) -> dict[str, Any]:
    code, out, err = invoke("identify", *args, "--bump", "--dry-run", "--json",
                            "--out", str(tmp_path / "id"))
    assert code == 0, err
    result: dict[str, Any] = json.loads(out.splitlines()[-1])
    return result


def template(tmp_path: Path, **bump: Any) -> Path:
    """A copy of the pid-loop template with its identify.bump changed by ``bump``."""
    data = yaml.safe_load((ROOT / "profiles" / "pid-loop.yaml").read_text())
    data["driver"]["modbus"]["map"] = str(ROOT / "profiles" / data["driver"]["modbus"]["map"])
    data["identify"]["bump"].update(bump)
    path = tmp_path / "loop.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize("seed", [0, 3])
def test_a_bump_identifies_the_templates_simulated_drive(tmp_path: Path, seed: int) -> None:
    result = bumped(tmp_path, "pid-loop", "--seed", str(seed))
    assert result["kind"] == "sopdt"
    assert result["parameters"] == pytest.approx(SIM, rel=0.15)
    # no set-point step: pv's response to the bump is the step the fit is measured on
    assert result["step"] is None
    assert {k: result["held"][k] for k in HELD} == HELD
    assert result["held"]["u"] == pytest.approx(25.0, abs=0.2)
    lines = read_journal(tmp_path / "id" / "journal.jsonl")
    assert [r["kind"] for r in lines] == ["before", "baseline", "restore"]
    before = dict(lines[0]["values"])
    assert {k: before[k] for k in HELD} == HELD
    # put back as read, the mode before the output it makes the drive ignore, read back
    assert [c for c, _ in lines[0]["values"]] == ["kp", "ki", "kd", "mode", "u_manual"]
    assert lines[-1]["written"] == before
    assert lines[-1]["verified"] is True
    meta = json.loads((tmp_path / "id" / "meta.json").read_text())
    assert meta["experiment"]["kind"] == "bump"
    assert meta["experiment"]["size"] == 10.0


def test_a_bump_recovers_a_given_fopdt_model(tmp_path: Path) -> None:
    result = bumped(tmp_path, "pid-loop", "--model", "fopdt:K=1.5,T=8,L=2,noise=0.05",
                    "--duration", "60")
    assert result["kind"] == "fopdt"
    assert result["parameters"] == pytest.approx({"K": 1.5, "T": 8.0, "L": 2.0}, rel=0.15)
    model = parse_model(result["model_file"])
    # the operating point the drive held, and the output that held it (50 / 1.5)
    assert model.options["setpoint"] == 50.0
    assert model.options["bias"] == pytest.approx(50.0 / 1.5, abs=0.2)
    data = yaml.safe_load(Path(result["model_file"]).read_text())
    experiment = data["fit"]["experiment"]
    assert experiment["kind"] == "bump" and experiment["output"] == "u_manual"
    assert experiment["to"] - experiment["from"] == pytest.approx(10.0)


class Writes:
    """The driver's writes as its backend receives them, in order."""

    def __init__(self) -> None:
        self.calls: list[dict[str, float]] = []

    def wrap(self, driver: Any) -> None:
        inner = driver._write

        def write(values: Mapping[str, float]) -> None:
            self.calls.append(dict(values))
            inner(values)

        driver._write = write

    def index(self, channel: str, value: float | None = None) -> list[int]:
        return [i for i, c in enumerate(self.calls)
                if channel in c and (value is None or c[channel] == pytest.approx(value))]


def test_manual_is_entered_holding_the_output_and_left_first(tmp_path: Path) -> None:
    p = plan("pid-loop", mode=DRY_RUN, out=tmp_path / "id", bump=True)
    writes = Writes()
    writes.wrap(p.driver)
    outcome = execute(p)
    u = outcome.held["u"]
    (into_manual,) = writes.index("mode", 1.0)
    # the manual output is set to the output held before the drive is switched to it
    (held_output,) = [i for i in writes.index("u_manual", u) if i < into_manual]
    assert writes.calls[into_manual] == {"mode": 1.0}
    (bump,) = writes.index("u_manual", u + 10.0)
    assert held_output < into_manual < bump
    # the put-back: automatic again, alone, before the manual output gets its old value
    (back_to_auto,) = writes.index("mode", 0.0)
    assert writes.calls[back_to_auto] == {"mode": 0.0}
    (old_output,) = writes.index("u_manual", HELD["u_manual"])
    assert bump < back_to_auto < old_output
    assert outcome.restored


def test_a_bump_out_of_the_outputs_limits_writes_nothing(tmp_path: Path) -> None:
    # the drive holds 25 %; 25 + 80 is past the manual output's 100 %
    p = plan(template(tmp_path, size=80.0), mode=DRY_RUN, out=tmp_path / "id", bump=True)
    writes = Writes()
    writes.wrap(p.driver)
    with pytest.raises(ProfileError) as caught:
        execute(p)
    assert writes.calls == []
    message = str(caught.value)
    assert "identify.bump.size" in message and "u_manual = 105" in message
    assert "nothing written" in message
    assert read_journal(tmp_path / "id" / "journal.jsonl") == []


def test_the_refused_bump_is_one_line_and_exit_2(tmp_path: Path) -> None:
    code, _, err = invoke("identify", str(template(tmp_path, size=-30.0)), "--bump",
                          "--dry-run", "--out", str(tmp_path / "id"))
    assert code == 2
    (line,) = err.strip().splitlines()
    assert "loop.yaml:" in line and "identify.bump.size" in line
    # the drive's output, averaged over its readings, is 25 give or take its noise
    assert "the bump, u_manual = -4.9" in line
    assert "is outside the limits of channel 'u_manual' [0, 100]" in line
    assert not (tmp_path / "id" / "model.yaml").exists()


@pytest.mark.parametrize(("bump", "says"), [
    ({"mode": "sp_active"}, "channel 'sp_active' of the machine is read-only"),
    ({"output": "u_manul"}, "the machine has no input 'u_manul' (did you mean 'u_manual'?)"),
    ({"manual": 2}, "2 is above the limits of channel 'mode' [0, 1]"),
    ({"size": 100.0}, "a bump of 100 does not fit in the limits of channel 'u_manual'"),
    ({"output": "kp"}, "channel 'kp' is written by the run (parameters.kp.write)"),
    ({"size": 0}, "a bump of 0 excites nothing"),
])
def test_a_bump_the_machine_cannot_take_is_refused_before_anything_opens(
        tmp_path: Path, bump: dict[str, Any], says: str) -> None:
    code, _, err = invoke("identify", str(template(tmp_path, **bump)), "--bump", "--dry-run",
                          "--out", str(tmp_path / "id"))
    assert code == 2, err
    assert says in err
    assert not (tmp_path / "id").exists()


def test_bump_needs_the_profiles_manual_mode_and_no_step(tmp_path: Path) -> None:
    code, _, err = invoke("identify", "pid-loop-can", "--bump", "--dry-run")
    assert code == 2
    assert "--bump: the profile names no manual mode: add identify.bump" in err
    code, _, err = invoke("identify", "pid-loop", "--bump", "--step", "5", "--dry-run")
    assert code == 2
    assert "--step steps the set-point; --bump bumps the output" in err


def test_the_confirmation_names_the_bumps_writes_and_their_put_back(tmp_path: Path) -> None:
    code, _, err = invoke("identify", "pid-loop", "--bump", "--out", str(tmp_path / "id"))
    assert code == 2
    assert "refusing to write to a machine without confirmation" in err
    assert "at 0 s: u_manual = the output the drive holds (u), then mode = 1 (manual)" in err
    assert "at 5 s: u_manual bumped by +10 from the output the drive holds" in err
    listed = [line.split(":")[0].strip() for line in err.splitlines()
              if line.endswith("read from the machine first")]
    assert listed == ["kp", "ki", "kd", "mode", "u_manual"]
    assert not (tmp_path / "id").exists()
