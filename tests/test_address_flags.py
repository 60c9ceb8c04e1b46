"""The machine's address on the command line (``run``/``apply`` ``--url``, ``--device-id``,
``--interface``, ``--channel``, ``--bitrate``): an override of the profile's driver section,
recorded in meta.json and used again by ``resume``."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest
from carlatune.drivers.can.driver import CanDriver

from carlatune import session
from carlatune.errors import UsageError
from tests.served import cli, env, journal, run, serving, summary
from tests.toy_plant import free_port


def test_can_flags_build_the_driver_on_that_bus(tmp_path: Path) -> None:
    plan = session.plan("linear-motor-can", mode=session.RUN, out=tmp_path / "r",
                        address={"interface": "virtual", "channel": "bench-7",
                                 "bitrate": 250000})
    assert isinstance(plan.driver, CanDriver)
    bus = plan.driver.bus_config
    assert (bus.interface, bus.channel, bus.bitrate) == ("virtual", "bench-7", 250000)
    assert plan.meta["address"] == {"interface": "virtual", "channel": "bench-7",
                                    "bitrate": 250000}
    # what the profile does not override stays the profile's (its map's bus options)
    plain = session.plan("linear-motor-can", mode=session.RUN, out=tmp_path / "p")
    assert isinstance(plain.driver, CanDriver)
    assert bus.options == plain.driver.bus_config.options
    assert plain.meta["address"] is None
    # the bus is python-can's: it opens
    with plan.driver:
        pass


def test_modbus_flags_override_the_map_address(tmp_path: Path) -> None:
    plan = session.plan("linear-motor-modbus", mode=session.RUN, out=tmp_path / "r",
                        address={"url": "tcp://10.0.0.9:1502", "device_id": 3})
    assert plan.driver.address() == "tcp://10.0.0.9:1502, device 3"


@pytest.mark.parametrize(("profile", "address", "flag"), [
    ("linear-motor-can", {"url": "tcp://127.0.0.1:1502"}, "--url"),
    ("linear-motor-modbus", {"bitrate": 500000}, "--bitrate"),
    ("linear-motor", {"channel": "can0"}, "--channel"),
])
def test_a_flag_of_another_driver_is_refused(profile: str, address: dict[str, object],
                                             flag: str) -> None:
    with pytest.raises(UsageError, match=rf"^{flag}: is a .* address, and profile "):
        session.plan(profile, mode=session.RUN, address=address)


def test_url_on_a_can_profile_exits_2_with_one_line(tmp_path: Path) -> None:
    out = run("run", "linear-motor-can", "--url", "tcp://127.0.0.1:1502", "--yes",
              "--out", str(tmp_path / "r"))
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "--url" in lines[0] and "can driver" in lines[0], out.stderr
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(("args", "culprit"), [
    (["--url", "udp://127.0.0.1:1"], "--url"),
    (["--device-id", "300"], "--device-id"),
])
def test_bad_values_exit_2_naming_the_flag(tmp_path: Path, args: list[str],
                                           culprit: str) -> None:
    out = run("run", "linear-motor-modbus", *args, "--yes", "--out", str(tmp_path / "r"))
    assert out.returncode == 2 and culprit in out.stderr, out.stderr
    assert not (tmp_path / "r").exists()


def test_unknown_can_interface_is_refused() -> None:
    with pytest.raises(UsageError, match=r"^--interface: unknown CAN interface 'virtaul'.*"
                                         r"virtual"):
        session.plan("linear-motor-can", mode=session.RUN, address={"interface": "virtaul"})


def test_a_dry_run_takes_no_address(tmp_path: Path) -> None:
    out = run("dry-run", "linear-motor-modbus", "--url", "tcp://127.0.0.1:1502")
    assert out.returncode == 2 and "--url" in out.stderr
    with pytest.raises(UsageError, match=r"^--url: a dry run opens no bus"):
        session.plan("linear-motor-modbus", mode=session.DRY_RUN,
                     address={"url": "tcp://127.0.0.1:1502"})


def kill_after_baseline(proc: subprocess.Popen[str], run_dir: Path,
                        limit: float = 120.0) -> None:
    """SIGKILL the run once its journal has its baseline trial; fails the test if the run
    ends first or never gets there within ``limit`` s (a bound only a hung run reaches)."""
    deadline = time.monotonic() + limit
    path = run_dir / "journal.jsonl"
    try:
        while not (path.exists() and '"kind": "baseline"' in path.read_text()):
            if proc.poll() is not None:
                pytest.fail(f"the run ended (exit {proc.returncode}) before its baseline "
                            f"was journaled: {proc.communicate()[1][-2000:]}")
            if time.monotonic() > deadline:
                pytest.fail("the run journaled no baseline: it hangs")
            time.sleep(0.005)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate()


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_run_reaches_the_flagged_address_and_resume_uses_it(tmp_path: Path) -> None:
    # the built-in profile, unedited, points at its map's address (port 5020, device 1);
    # the machine is served elsewhere, as another unit
    url = f"tcp://127.0.0.1:{free_port()}"
    run_dir = tmp_path / "run"
    with serving("linear-motor", "--modbus", url, "--device-id", "7",
                 log=tmp_path / "serve.log"):
        proc = subprocess.Popen(cli("run", "linear-motor-modbus", "--url", url,
                                    "--device-id", "7", "--yes", "--quiet", "--trials", "2",
                                    "--out", str(run_dir)),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=env())
        kill_after_baseline(proc, run_dir)
        meta = json.loads((run_dir / "meta.json").read_text())
        assert meta["address"] == {"url": url, "device_id": 7}
        assert journal(run_dir)[1]["status"] == "ok"  # the baseline reached the machine
        out = run("resume", str(run_dir), "--yes", "--json", "--quiet")
    assert out.returncode == 0, out.stderr
    # the confirmation names the address the flags gave, not the profile's (after the
    # warning that the killed run's machine lock was taken over)
    first = next(line for line in out.stderr.splitlines() if line.startswith("profile "))
    assert f"({url}, device 7)" in first
    result = summary(out)
    assert result["failed"] == 0 and result["restored"] is True
    kinds = [r["kind"] for r in journal(run_dir)]
    assert kinds.count("learn") >= 2 and kinds[-2:] == ["verify", "restore"]


def recorded_run(tmp_path: Path, mode: str, **address: object) -> Path:
    """A run directory as ``run`` (or ``dry-run``) leaves it before its first trial."""
    from carlatune.rundir import RunDir

    p = session.plan("linear-motor-modbus", mode=mode, out=tmp_path / mode,
                     address=address or None)
    with RunDir.create(p.run_path, p.profile.text, p.meta, p.files):
        pass
    return p.run_path


def test_resume_and_apply_rebuild_the_recorded_address_or_the_flags(tmp_path: Path) -> None:
    run_dir = recorded_run(tmp_path, session.RUN, url="tcp://10.0.0.9:1502", device_id=3)
    assert session.plan_resume(run_dir).driver.address() == "tcp://10.0.0.9:1502, device 3"
    # apply --url: the machine moved since; the unit id the run recorded stays
    moved = session.plan_resume(run_dir, {"url": "tcp://10.0.0.10:502"})
    assert moved.driver.address() == "tcp://10.0.0.10:502, device 3"
    with pytest.raises(UsageError, match=r"^--bitrate: is a can driver's address"):
        session.plan_resume(run_dir, {"bitrate": 500000})


def test_apply_to_a_dry_run_takes_no_address(tmp_path: Path) -> None:
    run_dir = recorded_run(tmp_path, session.DRY_RUN)
    with pytest.raises(UsageError, match=r"^--url: .* is a dry run"):
        session.plan_resume(run_dir, {"url": "tcp://10.0.0.10:502"})


def test_serve_device_id_is_modbus_only() -> None:
    from carlatune.drivers.serve.run import serve_machine

    with pytest.raises(UsageError, match=r"^--device-id: a Modbus unit id"):
        serve_machine("linear-motor", modbus=None, can="virtual:x", device_id=3)
