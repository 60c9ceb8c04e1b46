"""Faults through the whole loop: ``carlatune run`` against a served linear motor that dies,
stalls, refuses values, sends frames that do not decode, or goes silent on the bus. Each
ends with the documented exit code or carries on with journaled failed trials, after a
bounded number of attempts (counted, never timed), and journals the restore attempt
(docs/safety.md, docs/exit-codes.md)."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from carlatune.drivers.serve.maps import DEFAULT_CAN_GROUP

from tests.peers import SilentPeer
from tests.served import PROFILES, cli, env, journal, profile_copy, run, serving
from tests.served_machine import edit
from tests.toy_plant import free_port

pytestmark = pytest.mark.slow
FAST = {"timeout": 0.2, "retries": 1, "backoff": 0.05}  # a bounded, quick give-up
WINDOW = {"restore_window": 1}  # the restore's tries, over in a second
NOT_PUT_BACK = ("the values from before the run could not be put back on stroke, start "
                "within the 1 s restore window")


def wait_for_lines(run_dir: Path, n: int, proc: subprocess.Popen[str], limit: float) -> None:
    deadline = time.monotonic() + limit
    path = run_dir / "journal.jsonl"
    while time.monotonic() < deadline and proc.poll() is None:
        if path.is_file() and len(path.read_text().splitlines()) >= n:
            return
        time.sleep(0.02)
    if proc.poll() is not None:
        pytest.fail(f"the run ended (exit {proc.returncode}) before it journaled {n} lines")
    pytest.fail(f"the run did not journal {n} lines within {limit} s: it hangs")


def start_run(profile: Path, run_dir: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(cli("run", str(profile), "--yes", "--quiet", "--trials", "200",
                                "--out", str(run_dir), *extra),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env())


def finish(proc: subprocess.Popen[str], limit: float) -> tuple[int, str]:
    """The run's exit code and stderr; ``limit`` only stops a run that hangs."""
    try:
        _, err = proc.communicate(timeout=limit)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        pytest.fail(f"the run had not ended {limit:g} s after the fault: it hangs\n{err}")
    return proc.returncode, err


@pytest.mark.timeout(60)
def test_machine_killed_mid_trial(tmp_path: Path) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    profile = profile_copy("linear-motor-modbus", tmp_path, url=url, time_scale=5.0, **FAST)
    edit(profile, safety=WINDOW)
    with serving("linear-motor", "--modbus", url, "--time-scale", "5",
                 log=tmp_path / "serve.log") as server:
        proc = start_run(profile, tmp_path / "run")
        # the machine's values before the run, the baseline, one learning trial
        wait_for_lines(tmp_path / "run", 3, proc, 30)
        server.kill()  # a trial of 0.8 s is running now
        server.wait(10)
        code, err = finish(proc, 30)
    # the failed restore outranks the driver error that ended the run: exit 5, not 4
    assert code == 5, err
    assert "3 trials in a row failed" in err and f"connection to {url} failed" in err
    assert "(2 attempts)" in err  # retries: 1, as configured
    assert NOT_PUT_BACK in err and "Traceback" not in err
    lines = journal(tmp_path / "run")
    assert [r["status"] for r in lines if r["kind"] == "learn"][-3:] == ["failed"] * 3
    restores = [r for r in lines if r["kind"] == "restore"]  # tried through the window
    assert [r["attempt"] for r in restores] == list(range(1, len(restores) + 1))
    assert len(restores) >= 2
    assert all(r["kind"] == "restore" and r["status"] == "failed" for r in restores)
    assert all("Connection refused" in r["error"] and "(2 attempts)" in r["error"]
               for r in restores)


@pytest.mark.timeout(60)
def test_a_peer_that_never_answers(tmp_path: Path) -> None:
    with SilentPeer() as peer:
        profile = profile_copy("linear-motor-modbus", tmp_path, url=peer.url, **FAST)
        out = run("run", str(profile), "--yes", "--out", str(tmp_path / "run"), timeout=50)
        peer.wait_until_hung_up()
    # reading what the machine holds, before the first write, gets no answer: the run
    # stops there (a driver error), and nothing was written, so there is nothing to put back
    assert out.returncode == 4, out.stderr
    assert ("before the first write, reading what the machine holds failed: reading "
            "'stroke', 'start' (holding 0..3): no answer within 0.2 s (2 attempts); nothing "
            "was written") in out.stderr
    assert not (tmp_path / "run" / "journal.jsonl").exists()
    # one read x 2 attempts, each on a new connection but the first (made at open), and
    # nothing more: pymodbus did not retry on its own, and no write was ever sent
    assert len(peer.requests) == 2 and peer.connections == 2
    assert {r[7] for r in peer.requests} == {3}  # read holding registers


@pytest.mark.timeout(60)
def test_a_stalled_machine_mid_run(tmp_path: Path) -> None:
    url = f"tcp://127.0.0.1:{free_port()}"
    profile = profile_copy("linear-motor-modbus", tmp_path, url=url, time_scale=5.0, **FAST)
    edit(profile, safety=WINDOW)
    with serving("linear-motor", "--modbus", url, "--time-scale", "5",
                 log=tmp_path / "serve.log") as server:
        proc = start_run(profile, tmp_path / "run")
        wait_for_lines(tmp_path / "run", 3, proc, 30)
        server.send_signal(signal.SIGSTOP)  # the process holds its socket, answers nothing
        try:
            code, err = finish(proc, 30)
        finally:
            server.send_signal(signal.SIGCONT)
    assert code == 5, err  # the failed restore outranks the driver error
    assert "3 trials in a row failed" in err and "no answer within 0.2 s (2 attempts)" in err
    assert NOT_PUT_BACK in err
    lines = journal(tmp_path / "run")
    assert [r["status"] for r in lines if r["kind"] == "learn"][-3:] == ["failed"] * 3
    restores = [r for r in lines if r["kind"] == "restore"]  # tried through the window
    assert len(restores) >= 2 and all(r["status"] == "failed" for r in restores)
    assert all("no answer within 0.2 s (2 attempts)" in r["error"] for r in restores)


@pytest.mark.timeout(60)
def test_values_the_device_refuses_fail_their_trials_and_the_run_goes_on(
        tmp_path: Path) -> None:
    """A profile whose bounds exceed the device's: the device answers exception 3 (illegal
    data value) for a stroke above 1; those trials fail, the others run."""
    url = f"tcp://127.0.0.1:{free_port()}"
    mmap = yaml.safe_load((PROFILES / "maps" / "linear-motor.modbus.yaml").read_text())
    mmap["channels"]["stroke"]["high"] = 2.0  # what a wrong map would claim
    (tmp_path / "map.yaml").write_text(yaml.safe_dump(mmap))
    profile = profile_copy("linear-motor-modbus", tmp_path, url=url, time_scale=20.0)
    data = yaml.safe_load(profile.read_text())
    data["driver"]["modbus"]["map"] = str(tmp_path / "map.yaml")
    data["parameters"]["stroke"]["high"] = 2.0
    data.setdefault("safety", {})["max_failures"] = 50
    # first draws from a uniform density, half of them in the refused half of the range
    # (the default learner's search from the baseline would stay near 0.5 for its first
    # trials, and whether it crossed 1.0 would hang on the served plant's timing)
    data["learner"]["options"] = {"warm_start": False, "local_start": False}
    profile.write_text(yaml.safe_dump(data))
    with serving("linear-motor", "--modbus", url, "--time-scale", "20",
                 log=tmp_path / "serve.log"):
        out = run("run", str(profile), "--yes", "--trials", "20", "--seed", "1",
                  "--out", str(tmp_path / "run"))
    assert out.returncode == 0, out.stderr
    learn = [r for r in journal(tmp_path / "run") if r["kind"] == "learn"]
    refused = [r for r in learn if r["status"] == "failed"]
    assert refused and len(refused) < len(learn)
    for r in learn:
        assert (r["status"] == "failed") == (r["candidate"]["stroke"] > 1.0)
    for r in refused:
        assert "(holding 0, float32): Modbus exception 3 (illegal data value: the device " \
               "refused the value)" in r["error"]
        # the learner is told a penalty, not a measurement
        assert r["measured_reward"] is None and r["reward"] is not None
    assert journal(tmp_path / "run")[-1]["verified"] is True


def mismatched_dbc(tmp_path: Path) -> Path:
    """The served DBC as an outdated database might have it: Status4 (elapsed, done)
    multiplexed by its fifth byte, and ``done`` only in layout 1, which the machine never
    sends: every Status4 frame the machine sends fails to decode."""
    text = (PROFILES / "maps" / "linear-motor.dbc").read_text()
    old = ' SG_ done : 32|32@1+ (1,0) [0.0|1.0] "" Vector__XXX'
    assert old in text
    text = text.replace(old, ' SG_ layout M : 32|8@1+ (1,0) [0|255] "" Vector__XXX\n'
                             ' SG_ done m1 : 40|8@1+ (1,0) [0|1] "" Vector__XXX')
    path = tmp_path / "old.dbc"
    path.write_text(text.replace("SIG_VALTYPE_ 515 done : 1;", ""))
    return path


@pytest.mark.timeout(60)
def test_frames_that_do_not_decode(tmp_path: Path) -> None:
    port = free_port()
    profile = profile_copy("linear-motor-can", tmp_path, bus_options={"port": port},
                           time_scale=5.0, dbc=str(mismatched_dbc(tmp_path)))
    with serving("linear-motor", "--can", f"udp_multicast:{DEFAULT_CAN_GROUP},port={port}",
                 "--time-scale", "5", log=tmp_path / "serve.log"):
        out = run("run", str(profile), "--yes", "--out", str(tmp_path / "run"), timeout=50)
    assert out.returncode == 5, out.stderr
    assert ("the baseline trial failed: signal 'done' in frame 'Status4' (0x203): the last "
            "frame does not decode: expected multiplexer id 1, but got 0") in out.stderr
    lines = journal(tmp_path / "run")
    assert [(r["kind"], r.get("status")) for r in lines] == [
        ("before", None), ("baseline", "failed"), ("restore", "ok")]
    # a command frame has no read-back: the profile's values, sent, not verified
    assert lines[0]["read"] == [] and lines[-1]["verified"] is None
    assert lines[-1]["unverified"] == ["stroke", "start"]


@pytest.mark.timeout(60)
def test_stale_signals_when_the_machine_goes_quiet(tmp_path: Path) -> None:
    port = free_port()
    profile = profile_copy("linear-motor-can", tmp_path, bus_options={"port": port},
                           time_scale=5.0, stale_after=0.2)
    with serving("linear-motor", "--can", f"udp_multicast:{DEFAULT_CAN_GROUP},port={port}",
                 "--time-scale", "5", log=tmp_path / "serve.log") as server:
        proc = start_run(profile, tmp_path / "run")
        wait_for_lines(tmp_path / "run", 3, proc, 30)
        server.send_signal(signal.SIGSTOP)  # no more status frames
        try:
            code, err = finish(proc, 30)
        finally:
            server.send_signal(signal.SIGCONT)
    assert code == 4, err
    assert "3 trials in a row failed" in err
    assert "stale, last frame" in err and "(limit 0.2 s)" in err
    lines = journal(tmp_path / "run")
    assert [r["status"] for r in lines[-4:-1]] == ["failed"] * 3
    # the baseline is still sent: a CAN write needs no answer
    assert lines[-1]["kind"] == "restore" and lines[-1]["status"] == "ok"
