"""The ownership token (``safety.owner``, carlatune/owner.py): written to a spare register
after the run reads what the machine holds, read back before each trial, put back last;
another program's write there stops the run (exit 5) with everything put back."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import pytest
import yaml
from click.testing import CliRunner

from carlatune import session
from carlatune.cli import main
from carlatune.errors import ProfileError, SafetyStop
from carlatune.journal import Kind, TrialRecord
from carlatune.profile import parse_profile
from tests.served import journal, profile_copy, serving
from tests.served_machine import Run, operator
from tests.toy_plant import ServedModbus, free_port, toy_profile
from tests.toy_plant import register as register_toy

#: the spare register of the toy's map in these tests, and what the operator left in it
SPARE = {"table": "holding", "address": 10, "type": "uint16", "access": "rw", "low": 0,
         "high": 65535}
LEFT = 77.0


def toy(tmp_path: Path, url: str, served: ServedModbus, **safety: Any) -> Path:
    (tmp_path / "toy.modbus.yaml").write_text(served.map_text)
    path = tmp_path / "toy.yaml"
    path.write_text(toy_profile(
        "toy-owner", {"modbus": {"map": "toy.modbus.yaml", "url": url, "retries": 0}},
        parameters={"gain": {"low": 0.5, "high": 3.0}}, safety={"owner": "owner", **safety},
        stop={"trials": 4}))
    return path


def register(url: str, address: int, value: int | None = None) -> int:
    with operator(url) as c:
        if value is not None:
            assert not c.write_register(address, value, device_id=1).isError()
        r = c.read_holding_registers(address, count=1, device_id=1)
        assert not r.isError()
        return int(r.registers[0])


def gain(url: str) -> float:
    with operator(url) as c:
        r = c.read_holding_registers(2, count=2, device_id=1)  # the toy map's gain
        value: float = struct.unpack(">f", struct.pack(">HH", *r.registers))[0]
        return value


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_the_token_is_written_checked_before_each_trial_and_put_back(tmp_path: Path) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    with ServedModbus(url, extra={"owner": SPARE}) as served:
        register(url, 10, int(LEFT))
        plan = session.plan(toy(tmp_path, url, served), mode=session.RUN,
                            out=tmp_path / "run")
        summary = session.execute(plan)
        assert summary.restored and register(url, 10) == LEFT
        owner = [r for r in served.requests if r.address == 10]
    lines = journal(tmp_path / "run")
    trials = [r for r in lines if r["kind"] in ("baseline", "learn", "verify")]
    assert len(trials) == 6 and all(r["status"] == "ok" for r in trials)
    # read with the other channels first, then: the claim (read, write, read back), one
    # read before each trial, and last the operator's value written back
    writes = [r for r in owner if r.function_code in (6, 16)][1:]  # after the operator's
    assert len(writes) == 2 and writes[-1].registers == (int(LEFT),)
    token = writes[0].registers[0]
    assert token not in (0, int(LEFT))
    checks = [r for r in owner if r.function_code == 3 and r.count == 1]
    assert len(checks) >= 2 + len(trials)
    assert owner[-1].function_code in (3, 6, 16)
    assert dict(lines[0]["values"])["owner"] == LEFT  # journaled as every written channel


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_token_overwritten_mid_run_stops_it_with_everything_put_back(tmp_path: Path
                                                                        ) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    with ServedModbus(url, extra={"owner": SPARE}) as served:
        register(url, 10, int(LEFT))
        plan = session.plan(toy(tmp_path, url, served), mode=session.RUN,
                            out=tmp_path / "run")

        def intruder(rec: TrialRecord, _tuner: object) -> None:
            if rec.kind == Kind.LEARN and rec.trial == 2:
                register(url, 10, 4242)  # another program writes the spare register

        with pytest.raises(SafetyStop, match=r"another program wrote owner: it holds "
                                             r"4242, not this run's token"):
            session.execute(plan, progress=intruder)
        assert register(url, 10) == LEFT and gain(url) == pytest.approx(0.0)
    lines = journal(tmp_path / "run")
    assert [r["kind"] for r in lines] == ["before", "baseline", "learn", "learn", "restore"]
    assert lines[-1]["status"] == "ok" and lines[-1]["verified"] is True


def test_preflight_and_validate_check_the_owner_channel(tmp_path: Path) -> None:
    url = "tcp://127.0.0.1:9"
    served = ServedModbus(url, extra={"owner": SPARE,
                                      "wo": {**SPARE, "address": 11, "access": "w"},
                                      "bit": {**SPARE, "address": 12, "high": 1}})
    path = toy(tmp_path, url, served)
    ok = CliRunner().invoke(main, ["profiles", "validate", str(path)])
    assert ok.exit_code == 0, ok.output
    cases = {"nothing": "the machine has no input 'nothing'",
             "y": "is read-only",
             "wo": "cannot be read back from the machine",
             "bit": "leave fewer than two whole numbers"}
    for channel, why in cases.items():
        text = path.read_text().replace("owner: owner", f"owner: {channel}")
        bad = tmp_path / f"{channel}.yaml"
        bad.write_text(text)
        result = CliRunner().invoke(main, ["profiles", "validate", str(bad)])
        assert result.exit_code == 2, result.output
        line = result.output.strip().splitlines()[-1]
        assert f"{bad}:" in line and "safety.owner" in line and why in line, line
    # a channel the run writes anyway is no spare one
    with pytest.raises(ProfileError, match=r"safety\.owner: channel 'start' is written by "
                                           r"the run \(trial\.start\)"):
        parse_profile(path.read_text().replace("owner: owner", "owner: start"),
                      source=path)
    # a dry run simulates no spare register: the token is left out
    register_toy()
    dry = session.plan(path, mode=session.DRY_RUN, out=tmp_path / "dry")
    assert dry.profile.safety.owner is None


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_a_third_client_on_the_served_drive_stops_the_run_with_exit_5(tmp_path: Path
                                                                       ) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    profile = profile_copy("pid-loop", tmp_path, url=url, time_scale=20.0)
    data = yaml.safe_load(profile.read_text())
    del data["safety"]["watchdog"]  # 0.1 s of wall time at this scale: see test_e2e_pid_loop
    data["safety"]["owner"] = "owner"
    profile.write_text(yaml.safe_dump(data, sort_keys=False))
    with serving("pid-loop-sim", "--modbus", url, "--time-scale", "20",
                 log=tmp_path / "serve.log"):
        with operator(url) as c:  # the served drive's registers before the run
            start = list(c.read_holding_registers(0, count=9, device_id=1).registers)
        tuner = Run(profile, tmp_path / "run")
        try:
            tuner.wait_for_journal(3)  # what it held, the baseline, a learning trial
            with operator(url) as c:
                assert not c.write_register(8, 999, device_id=1).isError()
        finally:
            code = tuner.finish()
        with operator(url) as c:
            end = list(c.read_holding_registers(0, count=9, device_id=1).registers)
    assert code == 5, tuner.stderr
    assert "carlatune: error: another program wrote owner: it holds 999" in tuner.stderr
    assert end == start  # kp, ki, kd, sp and the spare register as the run found them
    lines = journal(tmp_path / "run")
    assert lines[-1]["kind"] == "restore" and lines[-1]["verified"] is True
    assert "owner" in lines[0]["read"]
