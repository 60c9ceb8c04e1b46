"""One machine, one tuner: the per-machine lock of ``run``, ``resume`` and ``apply``
(carlatune/machinelock.py), keyed by the bus address, taken before the first read of the
machine and held until the values from before the run are put back."""

from __future__ import annotations

import json
import logging
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from carlatune.drivers.can.bus import BusConfig
from carlatune.drivers.modbus.driver import ModbusDriver
from carlatune.drivers.modbus.url import parse_url
from click.testing import CliRunner

from carlatune import session
from carlatune.cli import main
from carlatune.errors import MachineLocked, UsageError
from carlatune.machinelock import ENV, MachineLock, lock_dir
from tests.served import journal, profile_copy, run, serving
from tests.served_machine import Run, held, set_stroke
from tests.toy_plant import ServedModbus, free_port, toy_profile


def lock(key: str = "modbus tcp://127.0.0.1:9 device 1", run_dir: str = "runs/a",
         command: str = "run") -> MachineLock:
    return MachineLock(key, "tcp://127.0.0.1:9, device 1", run_dir=Path(run_dir),
                       command=command)


# -- the lock itself --------------------------------------------------------------------------
def test_a_second_lock_on_one_machine_is_refused_naming_the_holder(tmp_path: Path) -> None:
    first = lock(run_dir=str(tmp_path / "first"))
    with first:
        assert first.path.parent == lock_dir() == Path(os.environ[ENV])
        with pytest.raises(MachineLocked) as refused:
            lock(run_dir=str(tmp_path / "second")).acquire()
        text = str(refused.value)
        assert f"pid {os.getpid()}" in text and str(tmp_path / "first") in text
        assert "carlatune run of" in text and "nothing was written" in text
        assert refused.value.exit_code == 6
        # another machine is another lock
        with lock(key="modbus tcp://127.0.0.1:10 device 1"):
            pass
        # re-entrant in its own process: the command takes it, then the session again
        with first:
            assert first.held
        assert first.held
    assert not first.path.exists()  # let go: the file goes with it
    with lock(run_dir=str(tmp_path / "second")):  # and the next run gets it
        pass


def test_a_lock_left_by_a_dead_process_is_taken_over_with_a_warning(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    pid = int(dead.stdout)
    mine = lock()
    mine.path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    mine.path.write_text(json.dumps({"pid": pid, "command": "run", "run_dir": "runs/old"}))
    with caplog.at_level(logging.WARNING, "carlatune.machinelock"), mine:
        holder = json.loads(mine.path.read_text())
    assert holder["pid"] == os.getpid() and holder["command"] == "run"
    warned = [r.getMessage() for r in caplog.records]
    assert len(warned) == 1
    assert f"left by pid {pid}, carlatune run of runs/old" in warned[0]
    assert "no longer running" in warned[0]


def test_the_folder_of_the_locks_is_this_users_alone(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ENV)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path / "xdg"))
    assert lock_dir() == tmp_path / "xdg" / "carlatune"
    monkeypatch.delenv("XDG_RUNTIME_DIR")
    assert lock_dir().name == f"carlatune-{os.getuid()}"
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv(ENV, str(shared))
    with pytest.raises(UsageError, match="writable by others"):
        lock().acquire()
    shared.chmod(stat.S_IRWXU)
    with lock():
        pass


def test_the_key_is_the_bus_address_however_it_is_written(tmp_path: Path) -> None:
    def modbus(url: str, device: int = 1) -> str:
        return ModbusDriver(parse_url(url), {}, device_id=device).lock_key()

    assert modbus("tcp://localhost:5020") == modbus("tcp://127.0.0.1:5020") == \
        "modbus tcp://127.0.0.1:5020 device 1"
    assert modbus("tcp://127.0.0.1:5020", 2) != modbus("tcp://127.0.0.1:5020")
    assert modbus("tcp://127.0.0.1:5021") != modbus("tcp://127.0.0.1:5020")
    tty = tmp_path / "ttyUSB0"
    tty.touch()
    (tmp_path / "by-id").symlink_to(tty)
    assert modbus(f"rtu:{tmp_path / 'by-id'}?baudrate=9600") == \
        modbus(f"rtu:{tty}?baudrate=19200") == f"modbus rtu:{tty} device 1"

    from carlatune.drivers.can.dbc import CanLayout
    from carlatune.drivers.can.driver import CanDriver

    empty = CanLayout.__new__(CanLayout)

    def can(bus: BusConfig) -> str:
        driver = CanDriver.__new__(CanDriver)
        driver.bus_config, driver.layout = bus, empty
        return driver.lock_key()

    group = BusConfig("udp_multicast", "239.74.163.2", options={"port": 43113})
    assert can(group) == "can udp_multicast:239.74.163.2,port=43113"
    assert can(BusConfig("udp_multicast", "239.74.163.2", options={"port": 43114})) != \
        can(group)
    assert can(BusConfig("udp_multicast", "239.74.163.2", 500000, {"port": 43113})) == \
        can(group)
    # a dry run's plant is its own: no lock
    dry = session.plan("linear-motor-modbus", mode=session.DRY_RUN, out=tmp_path / "dry")
    assert dry.driver.lock_key() is None
    with dry.machine_lock():
        assert not list(lock_dir().glob("*.lock"))


def test_an_experiment_and_a_run_take_one_lock_on_one_machine(tmp_path: Path) -> None:
    from carlatune import experiment

    tank = Path(__file__).parent / "data" / "thirdparty" / "tank.yaml"
    identify = experiment.plan(tank, mode=session.RUN, out=tmp_path / "identify")
    tune = session.plan(tank, mode=session.RUN, out=tmp_path / "run")
    assert identify.machine_lock() is identify.machine_lock()  # made once, re-entrant
    by_identify = pytest.raises(MachineLocked, match=r"carlatune identify of .*identify")
    with identify.machine_lock(), by_identify:
        tune.machine_lock().__enter__()
    with tune.machine_lock(), pytest.raises(MachineLocked, match=r"carlatune run of .*run"):
        identify.machine_lock().__enter__()
    # nothing was opened or written: the plans only name the machine
    assert not (tmp_path / "identify").exists() and not (tmp_path / "run").exists()


# -- run, resume and apply --------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.timeout(120)
def test_run_resume_and_apply_on_a_locked_machine_exit_6_and_send_nothing(
        tmp_path: Path) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    with ServedModbus(url) as served:
        (tmp_path / "toy.modbus.yaml").write_text(served.map_text)
        profile = tmp_path / "toy.yaml"
        profile.write_text(toy_profile(
            "toy-lock", {"modbus": {"map": "toy.modbus.yaml", "url": url, "retries": 0}},
            parameters={"gain": {"low": 0.5, "high": 3.0}}, stop={"trials": 1}))
        done = session.plan(profile, mode=session.RUN, out=tmp_path / "done")
        session.execute(done)  # a finished run, to resume and to apply
        assert [r["kind"] for r in journal(tmp_path / "done")][-1] == "restore"
        key = done.driver.lock_key()
        assert key is not None
        holder = MachineLock(key, url, run_dir=tmp_path / "holder", command="run")
        sent = len(served.requests)
        with holder:
            for args in (["run", str(profile), "--yes", "--out", str(tmp_path / "new")],
                         ["resume", str(tmp_path / "done"), "--yes"],
                         ["apply", str(tmp_path / "done"), "--yes", "--force"]):
                result = CliRunner().invoke(main, args)
                assert result.exit_code == 6, (args, result.output)
                assert f"pid {os.getpid()}, carlatune run of {tmp_path / 'holder'}" in \
                    result.output
            # refused before the run directory is made and before a request is sent
            assert not (tmp_path / "new").exists()
            assert len(served.requests) == sent
        # let go, apply goes through
        result = CliRunner().invoke(main, ["apply", str(tmp_path / "done"), "--yes",
                                           "--force"])
        assert result.exit_code == 0, result.output
        assert len(served.requests) > sent


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_two_tuner_processes_on_one_served_machine(tmp_path: Path) -> None:
    port = free_port()
    url = f"tcp://127.0.0.1:{port}"
    profile = profile_copy("linear-motor-modbus", tmp_path, url=url, time_scale=5.0)
    (tmp_path / "other").mkdir()
    # the same machine under another name for its host
    other = profile_copy("linear-motor-modbus", tmp_path / "other",
                         url=f"tcp://localhost:{port}", time_scale=5.0)
    with serving("linear-motor", "--modbus", url, "--time-scale", "5",
                 log=tmp_path / "serve.log"):
        set_stroke(url, 0.3)
        first = Run(profile, tmp_path / "first")
        try:
            first.wait_for_journal(3)  # what it held, the baseline, a learning trial
            seconds = [run("run", str(p), "--yes", "--quiet", "--out", str(tmp_path / name))
                       for p, name in ((profile, "second"), (other, "third"))]
            first.signal(signal.SIGINT)
        finally:
            code = first.finish()
        assert held(url) == {"stroke": 0.3, "start": 0.0}
    for second, name in zip(seconds, ("second", "third"), strict=True):
        assert second.returncode == 6, second.stderr
        line = second.stderr.strip().splitlines()[-1]
        assert line.startswith("carlatune: error: ") and "another carlatune process" in line
        assert f"pid {first.proc.pid}, carlatune run of {(tmp_path / 'first').resolve()}" in \
            line
        assert not (tmp_path / name).exists()
    assert code == 130, first.stderr
    lines = journal(tmp_path / "first")
    assert lines[0]["kind"] == "before" and dict(lines[0]["values"])["stroke"] == \
        pytest.approx(0.3)
    assert lines[-1]["kind"] == "restore" and lines[-1]["verified"] is True
