"""The pid-loop templates end to end: ``carlatune serve pid-loop-sim`` serves the process
plant with the templates' own register map and DBC, and ``carlatune run`` tunes the
template against it, each in its own process, as a user rehearses a real drive."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml
from carlatune.drivers.serve.maps import DEFAULT_CAN_GROUP

from carlatune import session
from tests.served import journal, profile_copy, run, serving, summary
from tests.toy_plant import free_port

SEED = 2
TRIALS = 3
TIME_SCALE = 20.0   # a trial of 52 machine seconds takes 2.6 s
pytestmark = pytest.mark.slow


def template_copy(name: str, directory: Path, **driver: object) -> Path:
    """The template with its driver pointed at the served drive. Its watchdog goes: at a
    time scale of 20 its 2 machine seconds are 0.1 s of wall time, which a loaded
    computer's scheduler can miss between two reads; the run's steps are the template's."""
    path = profile_copy(name, directory, time_scale=TIME_SCALE, **driver)
    data = yaml.safe_load(path.read_text())
    del data["safety"]["watchdog"]
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def tune(profile: Path, run_dir: Path) -> dict[str, Any]:
    out = run("run", str(profile), "--yes", "--json", "--quiet", "--trials", str(TRIALS),
              "--seed", str(SEED), "--out", str(run_dir))
    assert out.returncode == 0, out.stderr
    return summary(out)


def dry_run_baseline_iae(tmp_path: Path) -> float:
    p = session.plan("pid-loop", mode=session.DRY_RUN, trials=1, seed=SEED,
                     out=tmp_path / "dry")
    session.execute(p)
    return float(journal(tmp_path / "dry")[1]["metrics"]["iae(pv)"])


def check_run(result: dict[str, Any], run_dir: Path, tmp_path: Path) -> list[dict[str, Any]]:
    lines = journal(run_dir)
    assert [r["kind"] for r in lines] == ["before", "baseline", *["learn"] * TRIALS,
                                          "verify", "restore"]
    assert result["failed"] == 0 and result["restored"] is True
    assert all(r["status"] == "ok" for r in lines[1:])
    # the same process as the dry run's, measured over the bus: the baseline's error is
    # the model's, give or take the sampling of a wall-clock loop
    iae = lines[1]["metrics"]["iae(pv)"]
    assert 0.7 < iae / dry_run_baseline_iae(tmp_path) < 1.4
    return lines


@pytest.mark.timeout(120)
def test_serve_pid_loop_sim_then_run_the_modbus_template(tmp_path: Path) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    profile = template_copy("pid-loop", tmp_path, url=url)
    with serving("pid-loop-sim", "--modbus", url, "--time-scale", str(TIME_SCALE),
                 "--seed", str(session.plant_seed(SEED)), log=tmp_path / "serve.log"):
        result = tune(profile, tmp_path / "run")
    lines = check_run(result, tmp_path / "run", tmp_path)
    # what the served drive held was read through the template's map, and put back
    assert dict(lines[0]["values"]) == {"kp": 1.0, "ki": pytest.approx(0.1), "kd": 0.0,
                                        "sp": 50.0}
    assert lines[0]["read"] == ["kp", "ki", "kd", "sp"]
    assert lines[-1]["verified"] is True
    assert lines[-1]["written"] == dict(lines[0]["values"])


@pytest.mark.timeout(120)
def test_serve_pid_loop_sim_then_run_the_can_template(tmp_path: Path) -> None:
    port = free_port()
    profile = template_copy("pid-loop-can", tmp_path, bus_options={"port": port})
    with serving("pid-loop-sim", "--can", f"udp_multicast:{DEFAULT_CAN_GROUP},port={port}",
                 "--time-scale", str(TIME_SCALE), "--seed", str(session.plant_seed(SEED)),
                 log=tmp_path / "serve.log"):
        result = tune(profile, tmp_path / "run")
    lines = check_run(result, tmp_path / "run", tmp_path)
    # commands cannot be read back: the baselines and safety.restore are put back, sent
    assert dict(lines[0]["values"]) == {"kp": 1.0, "ki": 0.1, "kd": 0.0, "sp": 50.0}
    assert lines[0]["read"] == []
    assert result["unverified"] == ["kp", "ki", "kd", "sp"]
