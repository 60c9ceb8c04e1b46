"""Options that must be finite or in range are refused where they are parsed, a served CAN
bus stays on this host unless told, a closed output pipe ends quietly, and a run on a
simulated profile does not claim to be on a machine."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from carlatune.drivers.can.bus import parse_bus
from carlatune.drivers.serve.run import host_only
from click.testing import CliRunner

from carlatune.cli import main
from carlatune.errors import EXIT_PIPE_CLOSED


@pytest.mark.parametrize("args", [
    ["serve", "linear-motor", "--modbus", "--time-scale", "inf"],
    ["serve", "linear-motor", "--modbus", "--time-scale", "nan"],
    ["serve", "linear-motor", "--modbus", "--time-scale", "0"],
    ["serve", "linear-motor", "--modbus", "--seed", "-5"],
    ["bench", "io", "--duration", "-1"],
    ["bench", "io", "--duration", "inf"],
    ["bench", "io", "--rounds", "0"],
])
def test_out_of_range_options_are_bad_input_naming_the_option(args: list[str]) -> None:
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2, r.output
    option = next(a for a in args if a.startswith("--") and a not in ("--modbus",))
    assert option in r.stderr
    assert "Traceback" not in r.stderr


def test_a_served_multicast_bus_stays_on_this_host_unless_told() -> None:
    served = host_only(parse_bus("udp_multicast:239.74.163.2,port=43113"))
    assert served.options["hop_limit"] == 0
    told = host_only(parse_bus("udp_multicast:239.74.163.2,port=43113,hop_limit=1"))
    assert told.options["hop_limit"] == 1
    # other interfaces have no such option
    assert "hop_limit" not in host_only(parse_bus("virtual:x")).options


def test_a_closed_output_pipe_ends_quietly_with_its_code() -> None:
    # a reader that went away before the first line (as `| head -0`): every write fails
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        r = subprocess.run([sys.executable, "-m", "carlatune", "profiles", "list"],
                           stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write_end)
    assert r.returncode == EXIT_PIPE_CLOSED, r.stderr
    assert r.stderr == ""


def test_run_on_a_simulated_profile_says_so(lag_profile: Path, tmp_path: Path) -> None:
    r = CliRunner().invoke(main, ["run", str(lag_profile), "--yes", "--trials", "3",
                                  "--quiet", "--out", str(tmp_path / "run")])
    assert r.exit_code == 0, r.output
    first = r.stdout.splitlines()[0]
    assert "on the simulated plant" in first and "machine" not in first
