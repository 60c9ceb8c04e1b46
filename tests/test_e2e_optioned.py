"""A machine whose plant takes options, end to end: ``carlatune serve wire-winder-round``
(the profile's name, so the plant gets its round flanges) and ``carlatune run
wire-winder-round-modbus`` (its generated twin, unchanged but for the test's address and time
scale), each in its own process.

A served plant runs on in wall-clock time between trials (the bobbin keeps filling), so the
run cannot repeat the dry run's numbers; what shows the options reached the served plant is
the machine itself: round flanges bend outwards as the bobbin fills, flat ones stay put.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from carlatune.drivers.modbus.driver import ModbusDriver

from carlatune import session
from tests.served import profile_copy, run, serving, summary
from tests.toy_plant import free_port

SEED = 3
TRIALS = 4
TIME_SCALE = 40.0   # a double stroke of about 40 s takes 1 s
pytestmark = pytest.mark.slow


def flanges(twin: Path) -> tuple[float, float]:
    """The flange positions the served machine reports, read through the twin's map."""
    import yaml

    section = yaml.safe_load(twin.read_text())["driver"]["modbus"]
    with ModbusDriver.from_config(section, base_dir=twin.parent) as driver:
        read = driver.read(["left_flange", "right_flange"])
    return read["left_flange"], read["right_flange"]


@pytest.mark.timeout(90)
@pytest.mark.parametrize(("served", "bends"), [("wire-winder-round", True),
                                               ("wire-winder", False)])
def test_an_optioned_profile_served_by_name_runs_its_twin(tmp_path: Path, served: str,
                                                          bends: bool) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    twin = profile_copy(f"{served}-modbus", tmp_path, url=url, time_scale=TIME_SCALE)
    with serving(served, "--modbus", url, "--time-scale", str(TIME_SCALE),
                 "--seed", str(session.plant_seed(SEED)), log=tmp_path / "serve.log") as proc:
        out = run("run", str(twin), "--yes", "--json", "--quiet", "--trials", str(TRIALS),
                  "--seed", str(SEED), "--out", str(tmp_path / "run"))
        assert proc.poll() is None
        left, right = flanges(twin)
    assert out.returncode == 0, out.stderr
    result: dict[str, Any] = summary(out)
    assert result["failed"] == 0 and result["restored"] is True
    lines = [json.loads(x) for x in (tmp_path / "run" / "journal.jsonl").read_text()
             .splitlines()]
    assert [r["kind"] for r in lines] == ["before", "baseline", *["learn"] * TRIALS,
                                          "verify", "restore"]
    assert all(r["status"] == "ok" for r in lines[1:])
    # a dozen layers in: round flanges have moved out (the right one 0.7 as far), flat not
    if bends:
        assert 50.0 < right < left < 50.5
    else:
        assert left == right == 50.0
