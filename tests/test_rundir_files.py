"""A run directory holds every file its profile refers to (register map, DBC, a dry run's
machine profile), so resume, export and report work once the originals are moved, edited
or deleted; an edited copy, or an edited profile.yaml, makes resume refuse."""

from __future__ import annotations

import hashlib
import json
import shutil
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from carlatune.drivers.serve.maps import generated_files
from click.testing import CliRunner

from carlatune import session
from carlatune.cli import main
from carlatune.errors import UsageError
from carlatune.journal import read_journal
from carlatune.profile.load import builtin_dir
from carlatune.rundir import RunDir
from tests.clihelp import carlatune, popen
from tests.toy_plant import NAME, ServedCan, ServedModbus, ToyLag, free_port, toy_profile

PROFILES = Path(__file__).resolve().parent.parent / "profiles"
TIME_SCALE = 20.0


def invoke(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.stdout, r.stderr


def meta(run: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((run / "meta.json").read_text())
    return data


def kinds(run: Path) -> list[str]:
    return [r["kind"] for r in read_journal(run / "journal.jsonl")]


def unfinished(profile: Path | str, run: Path, mode: str = session.DRY_RUN,
               trials: int = 2) -> None:
    """A run that stopped before its first trial: what ``execute`` writes before it opens
    the driver."""
    p = session.plan(profile, mode=mode, trials=trials, out=run)
    RunDir.create(p.run_path, p.profile.text, p.meta, p.files).release()


def export(run: Path) -> dict[str, Any]:
    code, out, err = invoke("export", str(run), "--format", "json")
    assert code == 0, err
    data: dict[str, Any] = json.loads(out)
    assert data["run"]["dir"] == str(run)
    return data


# -- a field-bus profile's dry run: its machine is a sibling simulated profile -------------

def tank(folder: Path) -> Path:
    """fopdt-pid-modbus copied into ``folder`` with its register map beside it and, as its
    machine, a sibling simulated profile whose plant options are not the built-in's."""
    folder.mkdir()
    text = (PROFILES / "fopdt-pid-modbus.yaml").read_text()
    for old, new in (("map: maps/fopdt-pid.modbus.yaml", "map: tank.modbus.yaml"),
                     ("machine: fopdt-pid\n", "machine: tank\n"),
                     ("name: fopdt-pid-modbus\n", "name: tank-modbus\n"),
                     # more samples per trial: slow enough to be killed midway
                     ("sample_rate: 2 ", "sample_rate: 20 ")):
        assert old in text
        text = text.replace(old, new)
    (folder / "tank-modbus.yaml").write_text(text)
    shutil.copy(PROFILES / "maps" / "fopdt-pid.modbus.yaml", folder / "tank.modbus.yaml")
    sim = (PROFILES / "fopdt-pid.yaml").read_text()
    old = "options: {gain: 1.0, time_constant: 10.0,"
    assert old in sim
    sim = sim.replace("name: fopdt-pid\n", "name: tank\n").replace(
        old, "options: {gain: 1.6, time_constant: 6.0,")
    (folder / "tank.yaml").write_text(sim)
    return folder / "tank-modbus.yaml"


def wait_for_lines(journal: Path, n: int, limit: float = 60.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit:
        if journal.exists() and journal.read_text().count("\n") >= n:
            return
        time.sleep(0.005)
    raise AssertionError(f"{journal} never reached {n} lines")


def strip(run: Path) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in ("started", "ended")}
            for r in read_journal(run / "journal.jsonl")]


@pytest.mark.slow
def test_a_killed_dry_run_resumes_exports_and_reports_without_its_files(
        tmp_path: Path) -> None:
    profile = tank(tmp_path / "mine")
    args = ("--trials", "30", "--seed", "4", "--quiet")
    assert carlatune("dry-run", str(profile), *args, "--out", str(tmp_path / "whole")
                     ).returncode == 0
    cut = tmp_path / "cut"
    proc = popen("dry-run", str(profile), *args, "--out", str(cut))
    wait_for_lines(cut / "journal.jsonl", 3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert "restore" not in kinds(cut), "killed too late"

    # the simulated machine, and the register map the dry run checked as a run would
    files = meta(cut)["files"]
    assert set(files) == {"machine", "driver.modbus.map"}
    for key, name in (("machine", "tank.yaml"), ("driver.modbus.map", "tank.modbus.yaml")):
        assert files[key]["original"] == str((tmp_path / "mine" / name).absolute())
        copy = (cut / files[key]["copy"]).read_bytes()
        assert copy == (tmp_path / "mine" / name).read_bytes()
        assert files[key]["sha256"] == hashlib.sha256(copy).hexdigest()
    assert (cut / "profile.yaml").read_bytes() == profile.read_bytes()

    shutil.rmtree(tmp_path / "mine")
    r = carlatune("resume", str(cut), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["trials"] == 30
    # the same plant as the unbroken run: the machine's own options, from the copy
    assert strip(cut) == strip(tmp_path / "whole")
    assert export(cut)["profile"]["name"] == "tank-modbus"
    pytest.importorskip("matplotlib")
    code, _, err = invoke("report", str(cut))
    assert code == 0, err
    assert (cut / "report" / "report.html").is_file()


@pytest.mark.parametrize("edit", ["files/machine.yaml", "profile.yaml"])
def test_an_edited_copy_is_refused_in_one_line(tmp_path: Path, edit: str) -> None:
    run = tmp_path / "run"
    unfinished(tank(tmp_path / "mine"), run)
    target = run / edit
    text = target.read_text()
    if edit == "profile.yaml":
        text += "# a comment: still a valid profile, but not the one the run began with\n"
    else:
        text = text.replace("gain: 1.6", "gain: 2.0")
    target.write_text(text)
    r = carlatune("resume", str(run))
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert f"{target}: " in r.stderr
    assert not (run / "journal.jsonl").exists()


def test_a_copy_that_is_gone_is_refused(tmp_path: Path) -> None:
    run = tmp_path / "run"
    unfinished(tank(tmp_path / "mine"), run)
    (run / "files" / "machine.yaml").unlink()
    with pytest.raises(UsageError, match=r"files/machine\.yaml: cannot read the run's copy of "
                                         r"machine"):
        session.plan_resume(run)


def test_a_file_the_run_did_not_record_is_refused(tmp_path: Path) -> None:
    run = tmp_path / "run"
    unfinished("fopdt-pid-modbus", run)
    data = meta(run)
    del data["files"]["machine"]
    (run / "meta.json").write_text(json.dumps(data))
    # the built-in machine profile is still installed, but the run directory alone must do
    with pytest.raises(UsageError, match=r"machine: .*fopdt-pid\.yaml: the run directory "
                                         r"holds no copy of this file"):
        session.plan_resume(run)


def test_a_checkpoint_keeps_the_order_of_its_keys(tmp_path: Path) -> None:
    """A learner's state lists its parameters in the profile's order (kp, ki, kd); read
    back sorted, a resumed learner would give one parameter's draws to another."""
    run = RunDir.create(tmp_path / "run", "x", {})
    run.write_json("checkpoint.json", {"bounds": {"kp": [0, 1], "ki": [0, 1], "kd": [0, 1]}})
    assert list(run.read_json("checkpoint.json")["bounds"]) == ["kp", "ki", "kd"]


def test_a_run_made_before_runs_held_their_files_resumes_as_it_did(tmp_path: Path) -> None:
    run = tmp_path / "run"
    p = session.plan("fopdt-pid-modbus", mode=session.DRY_RUN, trials=1, out=run)
    # no files: no record of them
    RunDir.create(p.run_path, p.profile.text, p.meta).release()
    assert "files" not in meta(run)
    assert session.plan_resume(run).driver.kind == "sim"


def test_built_in_profiles_have_their_package_files_copied(tmp_path: Path) -> None:
    """The package can be upgraded under a run: its maps, DBCs and machine profiles too."""
    unfinished("fopdt-pid-can", tmp_path / "can", mode=session.RUN)
    files = meta(tmp_path / "can")["files"]
    assert {k: Path(v["original"]) for k, v in files.items()} == {
        "driver.can.map": builtin_dir() / "maps" / "fopdt-pid.can.yaml",
        "driver.can.dbc": builtin_dir() / "maps" / "fopdt-pid.dbc"}
    assert files["driver.can.dbc"]["copy"] == "files/driver.can.dbc.dbc"
    unfinished("fopdt-pid-modbus", tmp_path / "dry")
    files = meta(tmp_path / "dry")["files"]
    assert Path(files["machine"]["original"]) == builtin_dir() / "fopdt-pid.yaml"


# -- on the machine: Modbus against a served plant, CAN on python-can's virtual bus -------
def toy(driver: dict[str, Any]) -> str:
    return toy_profile(
        "toy-files", driver, parameters={"gain": {"low": 0.5, "high": 3.0}},
        # a CAN command has no read-back: what to put back; at time scale 20, 400 readings
        # a wall second, which a link falls behind
        safety={"restore": {"u": 0.0}, "sample_lag": None})


@pytest.mark.slow
def test_a_run_on_a_modbus_machine_resumes_with_its_map_edited_and_moved(
        tmp_path: Path) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    mine = tmp_path / "mine"
    mine.mkdir()
    served = ServedModbus(url, time_scale=TIME_SCALE)
    (mine / "toy.modbus.yaml").write_text(served.map_text)
    profile = mine / "toy.yaml"
    profile.write_text(toy({"modbus": {"map": "toy.modbus.yaml", "url": url, "retries": 0,
                                       "time_scale": TIME_SCALE}}))
    run = tmp_path / "run"
    # nothing listens yet: the run stops at its first connection, before any trial
    r = carlatune("run", str(profile), "--yes", "--out", str(run))
    assert r.returncode == 4, r.stderr
    assert set(meta(run)["files"]) == {"driver.modbus.map"}
    (mine / "toy.modbus.yaml").write_text("channels: {}\n")  # edited: no channel left
    mine.rename(tmp_path / "moved")
    with served:
        r = carlatune("resume", str(run), "--yes", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["restored"] is True
    assert kinds(run) == ["before", "baseline", "learn", "learn", "verify", "restore"]
    assert export(run)["run"]["finished"] is True


@pytest.fixture
def can_bus() -> Iterator[str]:
    """The toy plant served on a fresh virtual channel, in a thread."""
    with ServedCan(time_scale=TIME_SCALE) as served:
        yield served.channel


@pytest.mark.parametrize("layout", ["dbc beside the profile", "a map naming its dbc"])
def test_a_run_on_a_can_machine_resumes_without_its_dbc(tmp_path: Path, can_bus: str,
                                                        layout: str) -> None:
    mine = tmp_path / "mine"
    (mine / "maps").mkdir(parents=True)
    generated = generated_files(NAME, ToyLag())
    bus = {"interface": "virtual", "channel": can_bus, "bus_options": {},
           "time_scale": TIME_SCALE}
    if layout == "dbc beside the profile":
        (mine / "toy.dbc").write_text(generated[f"{NAME}.dbc"])
        commands = yaml.safe_load(generated[f"{NAME}.can.yaml"])["commands"]
        section = {"dbc": "toy.dbc", "commands": commands, **bus}
        recorded = {"driver.can.dbc"}
    else:
        # the map names its DBC relative to the map's own folder
        for name, text in generated.items():
            (mine / "maps" / name).write_text(text)
        section = {"map": f"maps/{NAME}.can.yaml", **bus}
        recorded = {"driver.can.map", "driver.can.dbc"}
    profile = mine / "toy.yaml"
    profile.write_text(toy({"can": section}))
    run = tmp_path / "run"
    unfinished(profile, run, mode=session.RUN)
    assert set(meta(run)["files"]) == recorded
    shutil.rmtree(mine)
    code, out, err = invoke("resume", str(run), "--yes", "--json")
    assert code == 0, err
    assert json.loads(out)["restored"] is True
    assert kinds(run) == ["before", "baseline", "learn", "learn", "verify", "restore"]
    assert export(run)["run"]["finished"] is True
