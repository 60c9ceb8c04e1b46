"""``carlatune run`` end to end against ``carlatune serve``, each in its own process: the
linear motor over Modbus TCP, CAN (udp_multicast) and Modbus RTU (a socat pty pair).

The served plant gets the seed a dry run gives its plant, so the medium is the only
difference: the run over the bus must recommend what the dry run with the same seed
recommends (float32 registers and frames shift rewards in the 7th digit, not the learner's
path), near the stroke the model says is optimal.
"""

from __future__ import annotations

import socket
import subprocess
from pathlib import Path
from typing import Any

import pytest
from carlatune.drivers.serve.maps import DEFAULT_CAN_GROUP
from carlatune.drivers.sim.linear_motor import LinearMotor

from carlatune import session
from carlatune.bench.references import linear_motor_optimal_stroke
from tests.served import SOCAT, journal, profile_copy, pty_pair, run, serving, summary
from tests.toy_plant import free_port

SEED = 3            # a seed whose 40 trials converge in the dry run (most do with the default)
TRIALS = 40
TIME_SCALE = 20.0   # a 4 s stroke window takes 0.2 s
pytestmark = pytest.mark.slow


def dry_run_stroke(tmp_path: Path, trials: int = TRIALS) -> float:
    plan = session.plan("linear-motor", mode=session.DRY_RUN, trials=trials, seed=SEED,
                        out=tmp_path / "dry")
    return session.execute(plan).best["stroke"]


def optimal_stroke() -> float:
    """The model's optimal stroke for the target time the built-in profile asks for."""
    from carlatune.profile import load_profile

    target = load_profile("linear-motor").reward.terms[0].target
    plant = LinearMotor()
    plant.reset(seed=session.plant_seed(SEED))
    return linear_motor_optimal_stroke(plant, target_time=target)


def tune(profile: Path, run_dir: Path, shown: str, trials: int = TRIALS) -> dict[str, Any]:
    out = run("run", str(profile), "--yes", "--json", "--quiet", "--trials", str(trials),
              "--seed", str(SEED), "--out", str(run_dir))
    assert out.returncode == 0, out.stderr
    # before writing, the run says where: the address the driver will use
    assert shown in out.stderr.splitlines()[0]
    return summary(out)


def check_tuned(result: dict[str, Any], run_dir: Path, tmp_path: Path, *,
                verified: bool | None, trials: int = TRIALS) -> None:
    lines = journal(run_dir)
    assert [r["kind"] for r in lines] == ["before", "baseline", *["learn"] * trials,
                                          "verify", "restore"]
    assert result["failed"] == 0 and result["restored"] is True
    restore = lines[-1]
    assert restore["status"] == "ok" and restore["verified"] is verified
    # put back what the machine held; where it cannot be read (CAN), the profile's values
    before = dict(lines[0]["values"])
    assert restore["written"] == before
    if verified is None:
        assert before == {"stroke": 0.5, "start": 0.0} and lines[0]["read"] == []
        assert result["unverified"] == ["stroke", "start"]
    stroke = result["best"]["stroke"]
    assert abs(stroke - dry_run_stroke(tmp_path, trials)) < 0.02


@pytest.mark.timeout(90)
def test_run_over_modbus_tcp_converges_as_the_dry_run(tmp_path: Path) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    profile = profile_copy("linear-motor-modbus", tmp_path, url=url, time_scale=TIME_SCALE)
    with serving("linear-motor", "--modbus", url, "--time-scale", str(TIME_SCALE),
                 "--seed", str(session.plant_seed(SEED)), log=tmp_path / "serve.log"):
        result = tune(profile, tmp_path / "run",
                      f"through the modbus driver ({url}, device 1, time scale 20)")
    check_tuned(result, tmp_path / "run", tmp_path, verified=True)
    assert abs(result["best"]["stroke"] - optimal_stroke()) < 0.03
    assert result["best_reward"] > 0.5  # the verify trial fires within ~25 ms of 0.3 s


@pytest.mark.timeout(90)
def test_run_over_can_udp_multicast_converges_as_the_dry_run(tmp_path: Path) -> None:
    port = free_port()
    profile = profile_copy("linear-motor-can", tmp_path, bus_options={"port": port},
                           time_scale=TIME_SCALE)
    with serving("linear-motor", "--can", f"udp_multicast:{DEFAULT_CAN_GROUP},port={port}",
                 "--time-scale", str(TIME_SCALE), "--seed", str(session.plant_seed(SEED)),
                 log=tmp_path / "serve.log"):
        result = tune(profile, tmp_path / "run", f"through the can driver (udp_multicast:"
                      f"{DEFAULT_CAN_GROUP},port={port}, time scale 20)")
    # a command frame has no read-back: the restore is written, not verified
    check_tuned(result, tmp_path / "run", tmp_path, verified=None)
    assert abs(result["best"]["stroke"] - optimal_stroke()) < 0.03


@pytest.mark.skipif(SOCAT is None, reason="socat is not installed (.ci/run installs it): "
                                          "no pty pair for Modbus RTU")
@pytest.mark.timeout(90)
def test_run_over_modbus_rtu_through_a_pty_pair(tmp_path: Path) -> None:
    # a serial line is slower per request: fewer trials, the same path as the dry run's
    trials = 15
    with pty_pair(tmp_path) as (a, b):
        profile = profile_copy("linear-motor-modbus", tmp_path,
                               url=f"rtu:{b}?baudrate=115200", time_scale=TIME_SCALE / 2)
        with serving("linear-motor", "--modbus", f"rtu:{a}?baudrate=115200",
                     "--time-scale", str(TIME_SCALE / 2),
                     "--seed", str(session.plant_seed(SEED)), log=tmp_path / "serve.log"):
            result = tune(profile, tmp_path / "run", f"(rtu:{b}?baudrate=115200&bytesize=8&"
                          "parity=N&stopbits=1, device 1, time scale 10)", trials)
    check_tuned(result, tmp_path / "run", tmp_path, verified=True, trials=trials)


def port_is_free(host: str, port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


@pytest.mark.timeout(90)
def test_the_issue_flow_with_no_address_given(tmp_path: Path) -> None:
    """``carlatune serve linear-motor --modbus`` then ``carlatune run linear-motor-modbus
    --yes``: no address anywhere, both read it from the machine's map file."""
    if not port_is_free("127.0.0.1", 5020):
        pytest.skip("127.0.0.1:5020, where the served machines listen by default, is in use")
    with serving("linear-motor", "--modbus", log=tmp_path / "serve.log") as proc:
        # machine time is wall time here: one learning trial (3 strokes of 4 s) is enough
        out = run("run", "linear-motor-modbus", "--yes", "--trials", "1",
                  "--out", str(tmp_path / "run"), timeout=60)
        assert proc.poll() is None
    assert out.returncode == 0, out.stderr
    assert "through the modbus driver (tcp://127.0.0.1:5020, device 1)" in out.stderr
    assert "values from before the run put back: yes, read back" in out.stdout
    lines = journal(tmp_path / "run")
    assert [r["kind"] for r in lines] == ["before", "baseline", "learn", "verify", "restore"]
    assert lines[0]["read"] == ["stroke", "start"]
    assert all(r["status"] == "ok" for r in lines[1:])
    assert lines[-1]["verified"] is True
    # the baseline stroke, measured over the bus, fires near 0.27 s as the model says
    fired = lines[1]["metrics"]["final(first_fire_time)"]
    assert 0.2 < fired < 0.35


def test_run_without_a_served_machine_is_a_driver_error(tmp_path: Path) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    profile = profile_copy("linear-motor-modbus", tmp_path, url=url, retries=0)
    out: subprocess.CompletedProcess[str] = run("run", str(profile), "--yes",
                                                "--out", str(tmp_path / "run"))
    assert out.returncode == 4
    assert f"connecting to {url}: connection to {url} failed" in out.stderr
    assert "Traceback" not in out.stderr
