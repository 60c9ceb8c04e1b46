"""Outages and signals through the whole loop, in processes: ``carlatune run`` against
``carlatune serve linear-motor --modbus`` that is killed and started again on the same port
(during a trial, during the restore, or for longer than the restore window), or sent
SIGHUP, SIGQUIT, SIGTERM or SIGINT, once or again during the restore.

Before each run the operator gives the served machine a stroke of its own (0.7; the served
default is 0): a machine started again holds it at the end only if the restore wrote it
after the restart. Every test ends by reading the served registers with a plain pymodbus
client, and by the documented exit code (docs/exit-codes.md, docs/safety.md)."""

from __future__ import annotations

import signal
import subprocess
import time
from contextlib import AbstractContextManager
from pathlib import Path

import pytest
from carlatune.drivers.sim.linear_motor import LinearMotor

from tests.served import journal, profile_copy, serving
from tests.served_machine import Run, edit, held, set_stroke
from tests.toy_plant import free_port

pytestmark = pytest.mark.slow
FAST = {"timeout": 0.2, "retries": 1, "backoff": 0.05}  # a quick give-up per request
OPERATOR = {"stroke": 0.7, "start": 0.0}
SCALE = "20"  # a 4 s stroke window takes 0.2 s
PUT_BACK = "values from before the run put back: yes, read back"


def setup(tmp_path: Path, **safety: object) -> tuple[str, Path]:
    assert LinearMotor().defaults()["stroke"] != OPERATOR["stroke"]
    url = f"tcp://127.0.0.1:{free_port()}"
    profile = profile_copy("linear-motor-modbus", tmp_path, url=url, time_scale=float(SCALE),
                           **FAST)
    if safety:
        edit(profile, safety=dict(safety))
    return url, profile


def serve(url: str, log: Path) -> AbstractContextManager[subprocess.Popen[str]]:
    return serving("linear-motor", "--modbus", url, "--time-scale", SCALE, log=log)


def restores(run_dir: Path) -> list[dict[str, object]]:
    return [r for r in journal(run_dir) if r["kind"] == "restore"]


def kill(server: subprocess.Popen[str]) -> None:
    server.kill()
    server.wait(10)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("outage", [1.0, 3.0])
def test_an_outage_during_the_trials_is_ridden_out(tmp_path: Path, outage: float) -> None:
    """Trials failing on the link wait before the next (0.5 s doubling to 5 s): with
    max_failures 20 the loop rides out any outage of a few seconds, then tunes on."""
    url, profile = setup(tmp_path, max_failures=20)
    with serve(url, tmp_path / "serve.log") as server:
        set_stroke(url, OPERATOR["stroke"])
        run = Run(profile, tmp_path / "run")
        run.wait_for_journal(3)  # before, baseline, a learning trial
        kill(server)
        time.sleep(outage)
    with serve(url, tmp_path / "again.log"):
        run.wait_for_line("the next trial in")
        done = run.journal_lines()
        run.wait_for_journal(done + 2)  # trials run again on the machine that came back
        run.signal(signal.SIGINT)
        code = run.finish()
        assert held(url) == OPERATOR
    assert code == 130, run.stderr
    assert run.last_line() == f"carlatune: interrupted by SIGINT; {PUT_BACK}"
    learn = [r for r in journal(tmp_path / "run") if r["kind"] == "learn"]
    failed = [i for i, r in enumerate(learn) if r["status"] == "failed"]
    assert failed and len(failed) < 20, run.stderr
    assert learn[failed[-1] + 1]["status"] == "ok"  # tuning went on after the outage
    assert restores(tmp_path / "run")[-1]["verified"] is True


@pytest.mark.timeout(120)
@pytest.mark.parametrize("outage", [1.0, 3.0])
def test_an_outage_that_ends_the_run_is_waited_out_by_the_restore(tmp_path: Path,
                                                                  outage: float) -> None:
    url, profile = setup(tmp_path, max_failures=1)
    with serve(url, tmp_path / "serve.log") as server:
        set_stroke(url, OPERATOR["stroke"])
        run = Run(profile, tmp_path / "run")
        run.wait_for_journal(3)
        kill(server)
        run.wait_for_line("could not put back the values from before the run")
        time.sleep(outage)
    with serve(url, tmp_path / "again.log"):
        code = run.finish()
        assert held(url) == OPERATOR
    # a driver error (the failed trial); the values are back, so not a safety stop
    assert code == 4, run.stderr
    assert "1 trial in a row failed" in run.last_line()
    lines = restores(tmp_path / "run")
    assert len(lines) >= 2 and lines[0]["status"] == "failed"
    assert lines[-1]["status"] == "ok" and lines[-1]["verified"] is True
    assert "; trying again in 0.5 s, for " in run.stderr


@pytest.mark.timeout(120)
@pytest.mark.parametrize("outage", [1.0, 3.0])
def test_an_outage_during_the_restore_is_waited_out(tmp_path: Path, outage: float) -> None:
    url, profile = setup(tmp_path, max_failures=20)
    with serve(url, tmp_path / "serve.log") as server:
        set_stroke(url, OPERATOR["stroke"])
        run = Run(profile, tmp_path / "run")
        run.wait_for_journal(3)
        kill(server)
        run.signal(signal.SIGINT)  # the restore starts with the machine gone
        run.wait_for_line("could not put back the values from before the run")
        time.sleep(outage)
    with serve(url, tmp_path / "again.log"):
        code = run.finish()
        assert held(url) == OPERATOR
    assert code == 130, run.stderr
    assert run.last_line() == f"carlatune: interrupted by SIGINT; {PUT_BACK}"
    lines = restores(tmp_path / "run")
    assert len(lines) >= 2 and all(r["status"] == "failed" for r in lines[:-1])
    assert "Connection refused" in str(lines[0]["error"])
    assert lines[-1]["status"] == "ok" and lines[-1]["verified"] is True


@pytest.mark.timeout(120)
@pytest.mark.parametrize("how", ["failures", "SIGTERM"])
def test_past_the_restore_window_the_channels_not_put_back_are_named(tmp_path: Path,
                                                                     how: str) -> None:
    url, profile = setup(tmp_path, max_failures=1 if how == "failures" else 20,
                         restore_window=2)
    with serve(url, tmp_path / "serve.log") as server:
        set_stroke(url, OPERATOR["stroke"])
        run = Run(profile, tmp_path / "run")
        run.wait_for_journal(3)
        kill(server)
        if how == "SIGTERM":
            run.signal(signal.SIGTERM)
        code = run.finish()
    # the machine is gone: a safety stop, whatever else ended the run
    assert code == 5, run.stderr
    cause = "1 trial in a row failed" if how == "failures" else "interrupted by SIGTERM"
    last = run.last_line()
    assert last.startswith(f"carlatune: error: {cause}"), run.stderr
    assert ("and the values from before the run could not be put back on stroke, start "
            "within the 2 s restore window (") in last
    assert "check them on the machine now" in last
    lines = restores(tmp_path / "run")
    assert len(lines) >= 2 and all(r["status"] == "failed" for r in lines)
    assert lines[-1]["not_put_back"] == ["stroke", "start"]
    assert "; trying again in 0.5 s, for " in run.stderr  # the rest of the 2 s


@pytest.mark.timeout(90)
@pytest.mark.parametrize("name", ["SIGHUP", "SIGQUIT", "SIGTERM", "SIGINT"])
def test_every_terminating_signal_puts_the_values_back(tmp_path: Path, name: str) -> None:
    url, profile = setup(tmp_path)
    with serve(url, tmp_path / "serve.log"):
        set_stroke(url, OPERATOR["stroke"])
        run = Run(profile, tmp_path / "run")
        run.wait_for_journal(3)
        run.signal(getattr(signal, name))
        code = run.finish()
        assert held(url) == OPERATOR
    assert code == 130, run.stderr
    assert f"interrupted by {name}: putting back the values from before the run" in run.stderr
    assert run.last_line() == f"carlatune: interrupted by {name}; {PUT_BACK}"
    last = journal(tmp_path / "run")[-1]
    assert last["kind"] == "restore" and last["verified"] is True


@pytest.mark.timeout(120)
@pytest.mark.parametrize(("first", "second"), [("SIGINT", "SIGINT"), ("SIGTERM", "SIGTERM"),
                                               ("SIGINT", "SIGHUP")])
def test_a_second_signal_does_not_cut_a_ramped_restore_short(tmp_path: Path, first: str,
                                                             second: str) -> None:
    """The machine at time scale 1 and a stroke ramped in steps of 0.008 a sample period
    (25 Hz): putting 0.5 back to 0.9 takes 50 steps, 2 s, in which the second signal
    lands."""
    url = f"tcp://127.0.0.1:{free_port()}"
    profile = edit(profile_copy("linear-motor-modbus", tmp_path, url=url, **FAST),
                   stroke={"max_step": 0.008})
    with serving("linear-motor", "--modbus", url, log=tmp_path / "serve.log"):
        set_stroke(url, 0.9)
        run = Run(profile, tmp_path / "run")
        deadline = time.monotonic() + 60
        while held(url)["stroke"] != 0.5:  # ramped to the baseline: its trial is running
            assert time.monotonic() < deadline and run.proc.poll() is None, run.stderr
            time.sleep(0.05)
        run.signal(getattr(signal, first))
        run.wait_for_line("putting back the values from before the run")
        run.signal(getattr(signal, second))
        code = run.finish()
        assert held(url) == {"stroke": 0.9, "start": 0.0}
    assert code == 130, run.stderr
    assert (f"carlatune: {second} during the restore: finishing the restore first"
            in run.stderr)
    assert run.last_line() == f"carlatune: interrupted by {first}; {PUT_BACK}"
    lines = restores(tmp_path / "run")
    assert [(r["attempt"], r["status"], r["verified"]) for r in lines] == [(1, "ok", True)]
