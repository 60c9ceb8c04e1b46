"""carlatune's promises on every way out of a run (docs/safety.md), checked against a drive
carlatune did not make: ``tests/thirdparty_drive.py``, a PID loop on a tank behind pymodbus'
server, with float32 gains in CDAB order and int16 readings, tuned through the profile
``tests/data/thirdparty/tank.yaml`` that a user would write from docs/profiles.md and
docs/drivers.md.

The promise: after a run, however it ends, every channel carlatune wrote (the gains and the
excitation's set-point) holds what it held before the run, the operator's values, and what
carlatune says about the restore is what the drive holds. The drive starts on the
operator's values (``OPERATOR``), which differ on purpose from the profile's baseline: the
baseline is only what the first trial measures.

Each test makes its plain checks first (the exit code, the journal, the messages) and its
promises last (:func:`promise`, what the drive holds from its own side).
"""

from __future__ import annotations

import json
import math
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml
from click.testing import CliRunner
from pymodbus.client import ModbusTcpClient
from pymodbus.exceptions import ModbusIOException

from carlatune.cli import main
from tests.served import ROOT, cli, env, profile_copy, serving
from tests.thirdparty_drive import (
    DEVICE_ID,
    FLOATS,
    OPERATOR,
    READINGS,
    Drive,
    Loop,
    float_words,
    running,
    words_float,
)
from tests.toy_plant import free_port

DATA = ROOT / "tests" / "data" / "thirdparty"
DRIVE = ROOT / "tests" / "thirdparty_drive.py"
TIME_SCALE = 20.0
#: every channel the tank profile writes: its gains, and sp through the excitation
WRITTEN = ("kp", "ki", "kd", "sp")
GAINS = ("kp", "ki", "kd")
BEFORE = {c: OPERATOR[c] for c in WRITTEN}



class Broken(AssertionError):
    """A promise of docs/safety.md that the run did not keep."""


def promise(kept: bool, message: str) -> None:
    if not kept:
        raise Broken(message)


def close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6)


def holds(held: Mapping[str, float], values: Mapping[str, float]) -> bool:
    return all(close(held[c], v) for c, v in values.items())


# -- the profile and the run ----------------------------------------------------------------
def tank_profile(directory: Path, port: int, *, driver: Mapping[str, Any] | None = None,
                 **sections: Mapping[str, Any]) -> Path:
    """A copy of the tank profile pointed at ``port``; ``driver`` keys go into its modbus
    section, other keywords update whole sections (``safety={...}``)."""
    data = yaml.safe_load((DATA / "tank.yaml").read_text())
    section = data["driver"]["modbus"]
    section["url"] = f"tcp://127.0.0.1:{port}"
    section["map"] = str(DATA / section["map"])
    section.update(driver or {})
    for key, changes in sections.items():
        data[key] = {**data.get(key, {}), **changes}
    path = directory / "tank.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@dataclass
class Finished:
    code: int
    out: str
    err: str
    journal: list[dict[str, Any]]

    @property
    def restore(self) -> dict[str, Any]:
        """The journal's last line: the outcome of the restore."""
        last = self.journal[-1]
        assert last["kind"] == "restore", self.err
        return last

    @property
    def says_restored(self) -> bool:
        return self.restore["status"] == "ok" and self.restore["verified"] is True

    def trials(self) -> list[dict[str, Any]]:
        return [r for r in self.journal if r["kind"] in ("baseline", "learn", "verify")]


class Run:
    """``carlatune run PROFILE --yes`` in a process of its own."""

    def __init__(self, profile: Path, run_dir: Path, *args: str) -> None:
        self.run_dir = run_dir
        self.proc = subprocess.Popen(
            cli("run", str(profile), "--yes", "--quiet", "--json", "--out", str(run_dir),
                *args),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env())

    def journal(self) -> list[dict[str, Any]]:
        path = self.run_dir / "journal.jsonl"
        if not path.is_file():
            return []
        # a line being written has no newline yet: only whole lines count
        return [json.loads(line) for line in path.read_text().split("\n")[:-1]]

    def wait_until(self, what: str, ready: Callable[[], bool], limit: float = 60) -> None:
        """Poll ``ready`` until it holds; ``limit`` only stops a hung test."""
        deadline = time.monotonic() + limit
        while not ready():
            if self.proc.poll() is not None:
                _, err = self.proc.communicate()
                pytest.fail(f"the run ended (exit {self.proc.returncode}) before {what}: "
                            f"{err}")
            if time.monotonic() > deadline:
                pytest.fail(f"no {what} within {limit} s")
            time.sleep(0.01)

    def wait_lines(self, n: int) -> None:
        self.wait_until(f"{n} journal lines", lambda: len(self.journal()) >= n)

    def send(self, sig: signal.Signals) -> None:
        self.proc.send_signal(sig)

    def finish(self, limit: float = 120) -> Finished:
        try:
            out, err = self.proc.communicate(timeout=limit)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate()
            pytest.fail(f"the run did not end within {limit} s: {err}")
        return Finished(self.proc.returncode, out, err, self.journal())


@contextmanager
def started(profile: Path, run_dir: Path, *args: str) -> Iterator[Run]:
    run = Run(profile, run_dir, *args)
    try:
        yield run
    finally:
        if run.proc.poll() is None:
            run.proc.kill()
            run.proc.communicate()


def check_put_back(done: Finished, held: Mapping[str, float]) -> None:
    """After a run that reached the drive for its restore: carlatune says it restored and
    verified, and the drive holds, for every channel written, what it held before."""
    assert done.says_restored, done.restore
    assert "Traceback" not in done.err, done.err
    promise(holds(held, BEFORE),
            f"the drive holds {held}, not the values it held before the run {BEFORE}")
    promise(holds(done.restore["written"], BEFORE) and set(done.restore["written"]) >=
            set(WRITTEN), f"the restore wrote {done.restore['written']}, not {BEFORE}")


# -- the drive itself -------------------------------------------------------------------------
def test_the_loop_follows_a_set_point_step_and_keeps_its_output_in_limits() -> None:
    loop = Loop()
    loop.settle_at(45.0)
    assert loop.pv == pytest.approx(45.0) and loop.u == pytest.approx(22.5)
    outputs = []
    for _ in range(600):  # 60 s
        loop.step(OPERATOR["kp"], OPERATOR["ki"], OPERATOR["kd"], 60.0, True)
        outputs.append(loop.u)
    assert loop.pv == pytest.approx(60.0, abs=0.05)
    assert min(outputs) >= 0.0 and max(outputs) <= 100.0
    # the dead time: the first 0.5 s of the step do not reach the level yet
    again = Loop()
    again.settle_at(45.0)
    for _ in range(5):
        again.step(1.2, 0.15, 0.1, 60.0, True)
    assert again.pv == pytest.approx(45.0)
    # a set-point out of reach saturates the output; the integral does not wind up meanwhile
    hard = Loop()
    hard.settle_at(45.0)
    for _ in range(600):
        hard.step(1.2, 0.15, 0.1, 250.0, True)
    wound = hard.integral
    for _ in range(600):
        hard.step(1.2, 0.15, 0.1, 250.0, True)
        assert hard.u == 100.0
    # it stopped where the output saturates (kp * e + integral = 100), far below the limit
    assert hard.integral == pytest.approx(wound) and hard.integral < 50.0


def test_manual_mode_holds_the_output() -> None:
    loop = Loop()
    loop.settle_at(45.0)
    for _ in range(100):
        loop.step(1.2, 0.15, 0.1, 60.0, False)
    assert loop.u == pytest.approx(22.5) and loop.pv == pytest.approx(45.0)


def test_registers_as_the_manual_says(tmp_path: Path) -> None:
    port = free_port()
    with running(port, time_scale=TIME_SCALE) as drive:
        client = ModbusTcpClient("127.0.0.1", port=port)
        assert client.connect()
        try:
            words = client.read_holding_registers(0, count=9, device_id=DEVICE_ID).registers
            for name, address in FLOATS.items():
                assert words_float(words[address:address + 2]) == pytest.approx(OPERATOR[name])
            # CDAB: the low word first; 45.0 is 0x42340000
            assert words[FLOATS["sp"]:FLOATS["sp"] + 2] == [0x0000, 0x4234]
            assert words[8] == 1
            inputs = client.read_input_registers(0, count=2, device_id=DEVICE_ID).registers
            assert inputs[READINGS["pv"]] == 4500 and inputs[READINGS["u"]] == 2250
            # a new set-point is followed, as the input registers show
            assert not client.write_registers(6, float_words(60.0),
                                              device_id=DEVICE_ID).isError()
            deadline = time.monotonic() + 60
            while drive.readings()["pv"] < 59.0:
                assert time.monotonic() < deadline, "the level never followed the set-point"
                time.sleep(0.02)
            pv = client.read_input_registers(0, count=1, device_id=DEVICE_ID).registers[0]
            assert 5800 < pv < 6200
            # what the drive cannot do is refused and changes nothing
            assert client.write_registers(0, float_words(500.0),
                                          device_id=DEVICE_ID).exception_code == 3
            assert client.read_coils(0, count=1, device_id=DEVICE_ID).exception_code == 1
            assert client.read_holding_registers(9, count=1,
                                                 device_id=DEVICE_ID).exception_code == 2
            assert drive.holding()["kp"] == pytest.approx(OPERATOR["kp"])
        finally:
            client.close()


def test_refused_writes_change_nothing_and_are_logged(tmp_path: Path) -> None:
    port = free_port()
    with running(port, time_scale=TIME_SCALE) as drive:
        client = ModbusTcpClient("127.0.0.1", port=port)
        assert client.connect()
        try:
            drive.refuse_writes(1, covering="ki", after=1)
            write = client.write_registers
            assert not write(0, float_words(2.0), device_id=DEVICE_ID).isError()  # kp only
            assert not write(2, float_words(0.3), device_id=DEVICE_ID).isError()  # let through
            assert write(0, [*float_words(3.0), *float_words(0.4)],
                         device_id=DEVICE_ID).exception_code == 4
            assert not write(2, float_words(0.5), device_id=DEVICE_ID).isError()  # rule spent
        finally:
            client.close()
        held = drive.holding()
        assert held["kp"] == pytest.approx(2.0) and held["ki"] == pytest.approx(0.5)
        answers = [(r.address, r.count, r.answer) for r in drive.writes()]
        assert answers == [(0, 2, "ok"), (2, 2, "ok"), (0, 4, "DEVICE_FAILURE"), (2, 2, "ok")]
        assert drive.writes()[2].holding["kp"] == pytest.approx(2.0)


def test_a_stalled_drive_answers_after_a_client_gives_up() -> None:
    port = free_port()
    with running(port, time_scale=TIME_SCALE) as drive:
        drive.stall = 1.0
        client = ModbusTcpClient("127.0.0.1", port=port, timeout=0.2, retries=0)
        assert client.connect()
        try:
            with pytest.raises(ModbusIOException):
                client.read_input_registers(0, count=2, device_id=DEVICE_ID)
        finally:
            client.close()
            drive.stall = 0.0


@contextmanager
def drive_process(port: int, state: Path) -> Iterator[subprocess.Popen[str]]:
    """The drive in a process of its own (so that it can be killed), until the block ends."""
    proc = subprocess.Popen([sys.executable, str(DRIVE), "--port", str(port), "--state",
                             str(state), "--time-scale", str(TIME_SCALE)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        if not line.startswith("listening on"):
            proc.kill()
            pytest.fail(f"the drive did not start: {line}{proc.communicate()[1]}")
        yield proc
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)


def state_file(path: Path) -> dict[str, float]:
    held: dict[str, float] = json.loads(path.read_text())["holding"]
    return held


def test_the_drive_keeps_its_registers_when_killed_and_started_again(tmp_path: Path) -> None:
    port, state = free_port(), tmp_path / "drive.json"
    with drive_process(port, state) as proc:
        assert holds(state_file(state), OPERATOR)
        client = ModbusTcpClient("127.0.0.1", port=port)
        assert client.connect()
        assert not client.write_registers(0, float_words(2.5), device_id=DEVICE_ID).isError()
        client.close()
        assert state_file(state)["kp"] == 2.5
        proc.kill()
        proc.wait(10)
    with drive_process(port, state):
        client = ModbusTcpClient("127.0.0.1", port=port)
        assert client.connect()
        words = client.read_holding_registers(0, count=8, device_id=DEVICE_ID).registers
        client.close()
    assert words_float(words[0:2]) == 2.5
    assert words_float(words[2:4]) == pytest.approx(OPERATOR["ki"])


def test_the_tank_profile_validates() -> None:
    out = CliRunner().invoke(main, ["profiles", "validate", str(DATA / "tank.yaml")])
    assert out.exit_code == 0, out.output
    assert "tank: 3 parameter(s), driver modbus" in out.output


# -- runs against the drive -------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_short_run_completes_against_the_drive(tmp_path: Path) -> None:
    port = free_port()
    with running(port, time_scale=TIME_SCALE) as drive, \
            started(tank_profile(tmp_path, port), tmp_path / "run", "--trials", "3") as run:
        done = run.finish()
    assert done.code == 0, done.err
    assert [r["kind"] for r in done.journal] == ["before", "baseline", "learn", "learn",
                                                 "learn", "verify", "restore"]
    # what the drive held, read before the first write, in the order it is put back
    assert done.journal[0]["read"] == list(WRITTEN)
    assert all(r["status"] == "ok" for r in done.journal[1:]), done.journal
    assert json.loads(done.out.splitlines()[-1])["restored"] is True
    assert all(r.answer == "ok" for r in drive.requests)
    # the baseline trial ran on the profile's baseline, and the excitation reached the drive
    sp_writes = [r.holding["sp"] for r in drive.writes() if r.covers("sp")]
    assert sp_writes[:2] == [60.0, 50.0]
    sampled = [r.holding for r in drive.requests if r.function == 4]
    assert holds(sampled[0], {"kp": 1.0, "ki": 0.1, "kd": 0.0})


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_normal_end_puts_back_what_the_drive_held(tmp_path: Path) -> None:
    port = free_port()
    with running(port, time_scale=TIME_SCALE) as drive, \
            started(tank_profile(tmp_path, port), tmp_path / "run", "--trials", "2") as run:
        done = run.finish()
        held = drive.holding()
    assert done.code == 0, done.err
    assert json.loads(done.out.splitlines()[-1])["restored"] is True
    check_put_back(done, held)


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize(("lines", "seed"), [(1, 1), (2, 2), (3, 3)])
def test_sigint_after_journal_lines_puts_back_what_the_drive_held(
        tmp_path: Path, lines: int, seed: int) -> None:
    port = free_port()
    with running(port, time_scale=TIME_SCALE) as drive, \
            started(tank_profile(tmp_path, port), tmp_path / "run", "--trials", "20",
                    "--seed", str(seed)) as run:
        run.wait_lines(lines)
        run.send(signal.SIGINT)
        done = run.finish()
        held = drive.holding()
    assert done.code == 130, done.err
    assert "interrupted" in done.err
    check_put_back(done, held)


def sp_on_the_drive(drive: Drive, value: float) -> Callable[[], bool]:
    return lambda: drive.holding()["sp"] == value


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_mid_step_puts_back_what_the_drive_held(tmp_path: Path,
                                                         sig: signal.Signals) -> None:
    """The signal lands while a learning trial's step (sp = 60) is on the drive."""
    port = free_port()
    with running(port, time_scale=TIME_SCALE) as drive, \
            started(tank_profile(tmp_path, port), tmp_path / "run", "--trials", "20") as run:
        run.wait_lines(2)  # what the drive held, and the baseline trial
        run.wait_until("sp = 60 on the drive", sp_on_the_drive(drive, 60.0))
        run.send(sig)
        done = run.finish()
        held = drive.holding()
    assert done.code == 130, done.err
    assert len(done.trials()) == 1  # the baseline; the trial stopped mid-step is not journaled
    check_put_back(done, held)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_watchdog_stop_puts_back_what_the_drive_held(tmp_path: Path) -> None:
    """The drive starts answering late (0.3 s, 6 machine seconds): slower than the
    watchdog's 2 machine seconds, within the driver's timeout, so it is the watchdog that
    stops the run, and the restore is answered, late."""
    port = free_port()
    profile = tank_profile(tmp_path, port, driver={"timeout": 2.0},
                           safety={"watchdog": 2.0})
    with running(port, time_scale=TIME_SCALE) as drive, \
            started(profile, tmp_path / "run", "--trials", "20") as run:
        run.wait_lines(2)  # what the drive held, and the baseline trial
        drive.stall = 0.3
        done = run.finish()
        held = drive.holding()
    assert done.code == 5, done.err
    assert "watchdog: a reading took" in done.err
    check_put_back(done, held)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_an_envelope_stop_puts_back_what_the_drive_held(tmp_path: Path) -> None:
    """The level transmitter fails high (+100 %): the next reading is above the envelope of
    95 %, and ``on_abort: stop`` ends the run."""
    port = free_port()
    profile = tank_profile(tmp_path, port, safety={"on_abort": "stop"})
    with running(port, time_scale=TIME_SCALE) as drive, \
            started(profile, tmp_path / "run", "--trials", "20") as run:
        run.wait_lines(2)  # what the drive held, and the baseline trial
        drive.sensor_offset = 100.0
        done = run.finish()
        held = drive.holding()
    assert done.code == 5, done.err
    assert "aborted: signal 'pv' =" in done.err and "rose above its envelope 95" in done.err
    check_put_back(done, held)


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize("held_meanwhile", [False, True], ids=["at-once", "run-held"])
def test_a_drive_killed_mid_trial_and_started_again(tmp_path: Path,
                                                    held_meanwhile: bool) -> None:
    """The drive is killed (SIGKILL) while a learning trial's step is on it and started
    again on the same port; the trial fails and, as ``max_failures: 1`` says, the run ends.
    ``run-held``: the run is stopped (SIGSTOP) until the drive is back, so that its restore
    reaches the new drive; ``at-once``: the restore races the drive's start. Either way what
    carlatune says about the restore must be what the drive holds."""
    port, state = free_port(), tmp_path / "drive.json"
    profile = tank_profile(tmp_path, port, driver={"retries": 0},
                           safety={"max_failures": 1})
    with drive_process(port, state) as first, \
            started(profile, tmp_path / "run", "--trials", "20") as run:
        run.wait_lines(2)  # what the drive held, and the baseline trial
        run.wait_until("sp = 60 on the drive", lambda: state_file(state)["sp"] == 60.0)
        if held_meanwhile:
            run.send(signal.SIGSTOP)
        first.kill()
        first.wait(10)
        with drive_process(port, state):
            if held_meanwhile:
                run.send(signal.SIGCONT)
            done = run.finish()
            held = state_file(state)
    assert done.code in (4, 5), done.err
    assert "1 trial in a row failed" in done.err and "Traceback" not in done.err
    failed = done.trials()[-1]
    assert failed["kind"] == "learn" and failed["status"] == "failed"
    if done.says_restored:
        assert done.code == 4, done.err
    else:
        assert done.code == 5, done.err
        assert "could not be put back" in done.err
    restore = done.restore
    promise(holds(restore["written"], BEFORE) and set(restore["written"]) >= set(WRITTEN),
            f"the restore wrote {restore['written']}, not {BEFORE}")
    if done.says_restored:
        promise(holds(held, BEFORE), f"the drive holds {held}, not {BEFORE}, though "
                                     "carlatune says it restored and verified them")


def gain_set(values: Mapping[str, float]) -> tuple[float, ...]:
    return tuple(float(values[g]) for g in GAINS)


def same_set(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return all(close(x, y) for x, y in zip(a, b, strict=True))


def collapse(sets: list[tuple[float, ...]]) -> list[tuple[float, ...]]:
    """Consecutive repeats merged."""
    out: list[tuple[float, ...]] = []
    for s in sets:
        if not out or not same_set(out[-1], s):
            out.append(s)
    return out


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_refused_write_in_the_middle_of_a_set(tmp_path: Path) -> None:
    """The drive refuses (exception 4) the first learning trial's write of ki, the second
    register of the set: that trial fails and no trial samples the level on a mixed set;
    and (the promise) the drive is never left on one: a set is one request."""
    port = free_port()
    with running(port, time_scale=TIME_SCALE) as drive:
        drive.refuse_writes(1, covering="ki", after=1)  # the baseline's goes through
        with started(tank_profile(tmp_path, port), tmp_path / "run", "--trials", "3") as run:
            done = run.finish()
        requests = list(drive.requests)
    assert done.code == 0, done.err
    trials = done.trials()
    assert trials[1]["kind"] == "learn" and trials[1]["status"] == "failed"
    assert "'ki'" in trials[1]["error"] and "Modbus exception 4" in trials[1]["error"]
    assert all(t["status"] == "ok" for t in trials if t is not trials[1]), trials
    refused = [i for i, r in enumerate(requests) if r.answer == "DEVICE_FAILURE"]
    assert len(refused) == 1
    # every sample of the level was taken on a complete set, the journaled one of its trial
    sampled = [gain_set(r.holding) for r in requests if r.function == 4]
    ran = [gain_set(t["written"]) for t in trials if t["status"] != "failed"]
    seen, journaled = collapse(sampled), collapse(ran)
    assert len(seen) == len(journaled), (seen, journaled)
    assert all(same_set(a, b) for a, b in zip(seen, journaled, strict=True)), (seen, journaled)
    after = next(r for r in requests[refused[0]:] if r.function == 4)
    assert any(same_set(gain_set(after.holding), s) for s in ran)
    # the promise: no request leaves the drive on a mixed set (a new kp with the old ki)
    complete = [gain_set(OPERATOR)] + [gain_set(r["written"]) for r in done.journal
                                        if "written" in r]
    mixed = [gain_set(r.holding) for r in requests if r.is_write
             and not any(same_set(gain_set(r.holding), s) for s in complete)]
    promise(not mixed, f"a write left the drive on a mixed set of gains: {mixed[:3]}")


# -- the same promises on the project's own served machine ------------------------------------
SERVED_SCALE = 40.0
SERVED_BEFORE = {"kp": 1.2, "ki": 0.15, "kd": 0.1, "start": 0.0}


def served_registers(client: ModbusTcpClient) -> dict[str, float]:
    """kp, ki, kd and start of the served fopdt-pid (float32, big-endian, holding 0..9)."""
    words = client.read_holding_registers(0, count=10, device_id=1).registers
    names = {"kp": 0, "ki": 2, "kd": 4, "start": 8}
    return {n: struct.unpack(">f", struct.pack(">HH", *words[a:a + 2]))[0]
            for n, a in names.items()}


@contextmanager
def served_fopdt(tmp_path: Path) -> Iterator[tuple[Path, ModbusTcpClient]]:
    """``carlatune serve fopdt-pid --modbus`` holding the operator's gains (written with a
    plain client), its twin profile pointed at it, and that client."""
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
            assert holds(served_registers(client), SERVED_BEFORE)
            yield profile, client
        finally:
            client.close()


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_served_machine_normal_end_puts_back_what_it_held(tmp_path: Path) -> None:
    with served_fopdt(tmp_path) as (profile, client), \
            started(profile, tmp_path / "run", "--trials", "1") as run:
        done = run.finish(160)
        held = served_registers(client)
    assert done.code == 0, done.err
    assert done.says_restored, done.restore
    promise(holds(held, SERVED_BEFORE), f"the served machine holds {held}, not the values it "
                                        f"held before the run {SERVED_BEFORE}")


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_served_machine_sigint_mid_trial_puts_back_what_it_held(tmp_path: Path) -> None:
    with served_fopdt(tmp_path) as (profile, client), \
            started(profile, tmp_path / "run", "--trials", "5") as run:
        run.wait_lines(2)  # what the drive held, and the baseline trial
        run.wait_until("a trial started on the served machine",
                       lambda: served_registers(client)["start"] == 1.0, limit=120)
        run.send(signal.SIGINT)
        done = run.finish()
        held = served_registers(client)
    assert done.code == 130, done.err
    assert done.says_restored, done.restore
    promise(holds(held, SERVED_BEFORE), f"the served machine holds {held}, not the values it "
                                        f"held before the run {SERVED_BEFORE}")
