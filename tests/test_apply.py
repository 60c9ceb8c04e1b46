"""``carlatune apply``: a run's recommended values written into the machine, read back from
the machine's own side, and taken out again with ``--undo``; refused for a run whose tuned
values lost to the baseline or that has no verification trial."""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml
from click.testing import CliRunner
from pymodbus.client import ModbusTcpClient

from carlatune.cli import main
from carlatune.journal import read_journal
from tests.served import profile_copy, serving
from tests.served import run as carlatune
from tests.thirdparty_drive import OPERATOR, running
from tests.toy_plant import free_port

DATA = Path(__file__).resolve().parent / "data" / "thirdparty"
SERVED_SCALE = 40.0
#: what the served machine holds before anything (the operator's gains)
SERVED_BEFORE = {"kp": 1.2, "ki": 0.15, "kd": 0.1}
GAINS = ("kp", "ki", "kd")


def close(held: Mapping[str, float], values: Mapping[str, float]) -> bool:
    # float32 registers hold about 7 significant digits
    return all(math.isclose(held[c], v, rel_tol=1e-6, abs_tol=1e-6) for c, v in values.items())


def weak_baseline(path: Path, **values: float) -> Path:
    """A gains file whose baseline a tuned result beats: the verification trial wins, so
    apply has tuned values to apply."""
    path.write_text(yaml.safe_dump({"parameters": {n: {"value": v} for n, v in values.items()}}))
    return path


def writes(run: Path) -> dict[str, float]:
    data = yaml.safe_load((run / "gains.yaml").read_text())
    assert data["run"]["recommends"] == "tuned", data["run"]
    return {c: w["value"] for c, w in data["writes"].items()}


def words_float(words: Sequence[int]) -> float:
    value: float = struct.unpack(">f", struct.pack(">HH", *words))[0]
    return value


def served_gains(client: ModbusTcpClient) -> dict[str, float]:
    """kp, ki, kd of the served fopdt-pid, read with a plain client (float32, big-endian,
    holding 0..5)."""
    words = client.read_holding_registers(0, count=6, device_id=1).registers
    return {n: words_float(words[a:a + 2]) for n, a in (("kp", 0), ("ki", 2), ("kd", 4))}


@contextmanager
def served_fopdt(tmp_path: Path) -> Iterator[tuple[Path, ModbusTcpClient]]:
    url = f"tcp://127.0.0.1:{free_port()}"
    profile = profile_copy("fopdt-pid-modbus", tmp_path, url=url, time_scale=SERVED_SCALE)
    with serving("fopdt-pid", "--modbus", url, "--time-scale", str(SERVED_SCALE),
                 log=tmp_path / "serve.log"):
        client = ModbusTcpClient("127.0.0.1", port=int(url.rsplit(":", 1)[1]))
        assert client.connect()
        try:
            for name, address in (("kp", 0), ("ki", 2), ("kd", 4)):
                words = list(struct.unpack(">HH", struct.pack(">f", SERVED_BEFORE[name])))
                assert not client.write_registers(address, words, device_id=1).isError()
            yield profile, client
        finally:
            client.close()


@dataclass
class Invoked:
    code: int
    out: str
    err: str


def invoke(*args: str) -> Invoked:
    """A command in this process (the toy plants are registered here only)."""
    r = CliRunner().invoke(main, list(args))
    return Invoked(r.exit_code, r.stdout, r.stderr)


def apply_lines(run: Path) -> list[dict[str, Any]]:
    return read_journal(run / "apply.jsonl")


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_apply_then_undo_on_a_served_machine(tmp_path: Path) -> None:
    run = tmp_path / "run"
    with served_fopdt(tmp_path) as (profile, client):
        base = weak_baseline(tmp_path / "weak.yaml", kp=0.1, ki=0.0, kd=0.0)
        done = carlatune("run", str(profile), "--yes", "--trials", "3", "--out", str(run),
                         "--baseline", str(base), "-q", timeout=200)
        assert done.returncode == 0, done.stderr
        assert close(served_gains(client), SERVED_BEFORE)  # the run put them back
        new = writes(run)
        assert set(new) == set(GAINS)

        applied = carlatune("apply", str(run), "--yes")
        assert applied.returncode == 0, applied.stderr
        held = served_gains(client)
        assert close(held, new), (held, new)
        for c in GAINS:  # what it shows: channel, what it held, what it writes
            assert f"  {c}: {SERVED_BEFORE[c]:g} -> {new[c]:g} " in applied.stderr
        assert "read back: kp, ki, kd" in applied.stdout
        before, outcome = apply_lines(run)
        assert before["kind"] == "before" and close(dict(before["before"]["values"]),
                                                    SERVED_BEFORE)
        assert outcome["kind"] == "apply" and outcome["status"] == "ok"
        assert outcome["verified"] == list(GAINS)

        undone = carlatune("apply", "--undo", str(run), "--yes")
        assert undone.returncode == 0, undone.stderr
        assert close(served_gains(client), SERVED_BEFORE)
        last = apply_lines(run)[-1]
        assert last["kind"] == "undo" and last["status"] == "ok"
        assert last["verified"] == list(GAINS)


def tank_profile(directory: Path, port: int) -> Path:
    data = yaml.safe_load((DATA / "tank.yaml").read_text())
    section = data["driver"]["modbus"]
    section["url"] = f"tcp://127.0.0.1:{port}"
    section["map"] = str(DATA / section["map"])
    path = directory / "tank.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_apply_then_undo_on_a_third_party_drive(tmp_path: Path) -> None:
    port = free_port()
    profile, run = tank_profile(tmp_path, port), tmp_path / "run"
    operator = {c: OPERATOR[c] for c in GAINS}
    with running(port) as drive:
        base = weak_baseline(tmp_path / "weak.yaml", kp=0.2, ki=0.0, kd=0.0)
        done = carlatune("run", str(profile), "--yes", "--trials", "3", "--out", str(run),
                         "--baseline", str(base), "-q", timeout=200)
        assert done.returncode == 0, done.stderr
        new = writes(run)
        assert set(new) == set(GAINS)
        # no terminal, no --yes: nothing is written
        refused = carlatune("apply", str(run))
        assert refused.returncode == 2 and "without confirmation" in refused.stderr
        assert close(drive.holding(), operator) and not (run / "apply.jsonl").exists()

        applied = carlatune("apply", str(run), "--yes")
        assert applied.returncode == 0, applied.stderr
        held = drive.holding()
        assert close(held, new), (held, new)
        assert held["sp"] == OPERATOR["sp"]  # only what the gains write

        undone = carlatune("apply", "--undo", str(run), "--yes")
        assert undone.returncode == 0, undone.stderr
        assert close(drive.holding(), operator)
    # the drive is gone: a driver error, one line
    gone = carlatune("apply", str(run), "--yes")
    assert gone.returncode == 4, gone.stderr
    assert gone.stderr.startswith("carlatune: error: ") and len(gone.stderr.splitlines()) == 1


def lose_verification(run: Path) -> None:
    """The run's verification trial made to score below its baseline trial (the journal's
    verify line edited), as a run whose tuned values lost has it."""
    path = run / "journal.jsonl"
    records = read_journal(path)
    base = next(r for r in records if r["kind"] == "baseline")
    verify = next(r for r in records if r["kind"] == "verify")
    verify["measured_reward"] = base["measured_reward"] - 1.0
    path.write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in records))


def test_a_run_whose_tuned_values_lost_is_refused_without_force(lag_profile: Path,
                                                                tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert invoke("dry-run", str(lag_profile), "--trials", "3", "--out", str(run),
                  "-q").code == 0
    lose_verification(run)
    refused = invoke("apply", str(run), "--yes")
    assert refused.code == 2 and len(refused.err.splitlines()) == 1
    assert "the tuned values did not beat it; pass --force" in refused.err
    assert not (run / "apply.jsonl").exists()
    # forced: the gains file's recommendation, the baseline, to the run's simulated plant
    forced = invoke("apply", str(run), "--yes", "--force")
    assert forced.code == 0, forced.err
    assert "simulated plant" in forced.err
    assert apply_lines(run)[0]["writing"] == {"kp": 1.0}


def test_a_run_without_verification_is_refused_without_force(lag_profile: Path,
                                                              tmp_path: Path) -> None:
    text = lag_profile.read_text().replace("stop:\n  trials: 20", "stop:\n  trials: 20\n"
                                                                    "  verify: false")
    lag_profile.write_text(text)
    run = tmp_path / "run"
    assert invoke("dry-run", str(lag_profile), "--trials", "3", "--out", str(run),
                  "-q").code == 0
    refused = invoke("apply", str(run), "--yes")
    assert refused.code == 2 and "no verification trial" in refused.err
    assert invoke("apply", str(run), "--yes", "--force").code == 0


def test_undo_without_an_apply_is_refused(lag_profile: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert invoke("dry-run", str(lag_profile), "--trials", "2", "--out", str(run),
                  "-q").code == 0
    undone = invoke("apply", "--undo", str(run), "--yes")
    assert undone.code == 2 and "no apply to undo" in undone.err


def test_undo_from_a_damaged_apply_record_is_refused_writing_nothing(
        lag_profile: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert invoke("dry-run", str(lag_profile), "--trials", "2", "--out", str(run),
                  "-q").code == 0
    assert invoke("apply", str(run), "--yes", "--force").code == 0
    journal = run / "apply.jsonl"
    lines = [json.loads(line) for line in journal.read_text().splitlines()]
    for line in lines:
        if line["kind"] == "before":
            del line["before"]["values"]  # an edit that loses what the machine held
    journal.write_text("".join(json.dumps(line) + "\n" for line in lines))
    undone = invoke("apply", "--undo", str(run), "--yes")
    assert undone.code == 2, undone.err
    assert "apply.jsonl: the last apply's before line is not a record" in undone.err
    assert [line["kind"] for line in apply_lines(run)] == [line["kind"] for line in lines]


def test_a_value_that_does_not_read_back_is_a_safety_stop(
        lag_profile: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A machine that holds something other than what was written (a drive clamping a
    gain): exit 5, naming the channel, and the journal says so."""
    from carlatune.drivers.sim.driver import SimDriver

    run = tmp_path / "run"
    assert invoke("dry-run", str(lag_profile), "--trials", "3", "--out", str(run),
                  "-q").code == 0
    real = SimDriver._read_back
    calls: list[int] = []

    def clamping(self: SimDriver, names: Sequence[str]) -> Mapping[str, float]:
        held = dict(real(self, names))
        calls.append(1)
        if len(calls) > 1 and "kp" in held:  # the first read is what it held before
            held["kp"] = 0.5
        return held

    monkeypatch.setattr(SimDriver, "_read_back", clamping)
    # whichever values the gains file recommends (a 3-trial run may lose to its baseline)
    applied = invoke("apply", str(run), "--yes", "--force")
    assert applied.code == 5, applied.err
    assert "do not read back: read back kp = 0.5 (wrote " in applied.err
    outcome = apply_lines(run)[-1]
    assert outcome["kind"] == "apply" and outcome["status"] == "failed"
    assert outcome["error"].startswith("read back kp = 0.5")
