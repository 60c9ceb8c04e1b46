"""The fault suite's outages (issue 19; docs/safety.md, "On every way out"), against the
served linear motor and the third-party tank drive (tests/fault_machines.py): ``carlatune
run`` through a proxy (tests/modbus_proxy.py) whose link goes down for 0.3, 1, 3, 10 or 30
s, during a trial or at the restore's first write; a server stopped and started again on
the same port; a stall (connections accepted, nothing answered). Each case ends with every
written channel at its value from before the run, read from the server's side, or, past a
short restore window, with exit 5 and a line naming exactly the channels not put back.
Outcomes and counts are asserted, never how long anything took."""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

import pytest

from tests.fault_machines import (
    KINDS,
    PUT_BACK,
    Machine,
    close,
    machine,
    named_not_put_back,
    restores,
    trials,
)
from tests.modbus_proxy import FORWARD, ModbusProxy
from tests.served_machine import Run

pytestmark = pytest.mark.slow
FAST = {"timeout": 0.2, "retries": 1, "backoff": 0.05}  # a quick give-up per request
RIDE_OUT = {"max_failures": 20}  # waits of 0.5 s doubling to 5 s: some 80 s of outage
WINDOW = 2  # seconds of restore window where a case outlasts it on purpose
PHASES = ("trial", "restore")
#: the 10 and 30 s outages once per machine and phase; the short ones are the same cases
OUTAGES = [0.3, 1.0, 3.0, pytest.param(10.0, id="10.0"), pytest.param(30.0, id="30.0")]


class DownAtTheRestore:
    """A proxy rule: once armed, the restore's first write takes the link down (the
    request is lost with its connection) and sets ``fired``."""

    def __init__(self, m: Machine) -> None:
        self.machine = m
        self.proxy: ModbusProxy | None = None
        self.armed = False
        self.fired = threading.Event()

    def __call__(self, pdu: bytes) -> str | bytes:
        if self.armed and not self.fired.is_set() and self.machine.is_restore(pdu):
            assert self.proxy is not None
            self.proxy.go_down()
            self.fired.set()
        return FORWARD


def start(m: Machine, tmp_path: Path, proxy: ModbusProxy, **safety: object) -> Run:
    profile = m.profile(proxy.url, driver=FAST, safety={**RIDE_OUT, **safety})
    run = Run(profile, tmp_path / "run")
    run.wait_for_journal(3)  # before, the baseline trial, a learning trial: trials run
    return run


def until_tuning_again(run: Run) -> None:
    """Two more journal lines: trials ran on the machine that came back."""
    run.wait_for_journal(run.journal_lines() + 2, limit=90)


def check_put_back(m: Machine, run: Run, code: int) -> None:
    """The signal's exit and last line, the journal's outcome, and the machine's truth."""
    assert code == 130, run.stderr
    assert run.last_line() == f"carlatune: interrupted by SIGINT; {PUT_BACK}", run.stderr
    last = restores(run.run_dir)[-1]
    assert last["status"] == "ok" and last["verified"] is True, last
    assert m.not_at_before() == [], (m.held(), m.before)


@pytest.mark.timeout(180)
@pytest.mark.parametrize("outage", OUTAGES)
@pytest.mark.parametrize("phase", PHASES)
@pytest.mark.parametrize("kind", KINDS)
def test_an_outage_is_waited_out(tmp_path: Path, kind: str, phase: str,
                                 outage: float) -> None:
    with machine(kind, tmp_path) as m:
        rule = DownAtTheRestore(m)
        with ModbusProxy(("127.0.0.1", m.port), rule) as proxy:
            rule.proxy = proxy
            run = start(m, tmp_path, proxy)
            if phase == "trial":
                proxy.go_down()
                time.sleep(outage)
                proxy.come_back()
                until_tuning_again(run)
                run.signal(signal.SIGINT)
            else:
                rule.armed = True
                run.signal(signal.SIGINT)
                assert rule.fired.wait(60), run.stderr
                time.sleep(outage)
                proxy.come_back()
            code = run.finish(120)
            check_put_back(m, run, code)
    assert proxy.cut >= 1  # the link did go down under a connection
    lines = restores(run.run_dir)
    if phase == "restore":
        # the first attempt lost its write with the link; the last one, after it, worked
        assert len(lines) >= 2 and all(r["status"] == "failed" for r in lines[:-1]), lines
        assert all(r["verified"] is False for r in lines[:-1])
    else:
        assert [r["status"] for r in lines] == ["ok"], lines
        learn = [r for r in trials(run.run_dir) if r["kind"] == "learn"]
        failed = [i for i, r in enumerate(learn) if r["status"] == "failed"]
        if outage >= 1.0:  # a short one can fall between two requests' retries
            assert failed, run.stderr
        if failed:
            assert len(failed) < RIDE_OUT["max_failures"]
            assert learn[failed[-1] + 1]["status"] == "ok"  # tuning went on after it


@pytest.mark.timeout(180)
@pytest.mark.parametrize("phase", PHASES)
@pytest.mark.parametrize("kind", KINDS)
def test_a_server_restarted_on_the_same_port(tmp_path: Path, kind: str, phase: str) -> None:
    """No proxy: the run talks to the server itself, which is stopped and started again on
    its port. The served motor comes back at its defaults (stroke 0), the drive with the
    trial's gains from its state file: either holds the operator's values at the end only
    if the restore wrote them after the restart."""
    with machine(kind, tmp_path) as m:
        profile = m.profile(m.url, driver=FAST, safety=RIDE_OUT)
        run = Run(profile, tmp_path / "run")
        run.wait_for_journal(3)
        if phase == "restore":
            m.stop()
            run.signal(signal.SIGINT)
            run.wait_for_line("could not put back the values from before the run")
            m.start()
        else:
            m.stop()
            run.wait_for_line("the next trial in")  # a trial failed on the link
            m.start()
            until_tuning_again(run)
            run.signal(signal.SIGINT)
        code = run.finish(120)
        check_put_back(m, run, code)
    assert m.starts == 2
    lines = restores(run.run_dir)
    if phase == "restore":
        assert len(lines) >= 2 and lines[0]["status"] == "failed", lines
    else:
        assert [r["status"] for r in lines] == ["ok"], lines


@pytest.mark.timeout(180)
@pytest.mark.parametrize("phase", PHASES)
@pytest.mark.parametrize("kind", KINDS)
def test_a_stall_is_waited_out(tmp_path: Path, kind: str, phase: str) -> None:
    """For 3 s the proxy accepts connections and reads requests, and nothing answers."""
    with machine(kind, tmp_path) as m, ModbusProxy(("127.0.0.1", m.port)) as proxy:
        run = start(m, tmp_path, proxy)
        proxy.stalled.set()
        if phase == "restore":
            run.signal(signal.SIGINT)
            run.wait_for_line("could not put back the values from before the run")
        else:
            run.wait_for_line("the next trial in")
        time.sleep(3.0)
        proxy.stalled.clear()
        if phase == "trial":
            until_tuning_again(run)
            run.signal(signal.SIGINT)
        code = run.finish(120)
        check_put_back(m, run, code)
    assert proxy.swallowed >= 2
    lines = restores(run.run_dir)
    if phase == "restore":
        assert len(lines) >= 2 and lines[0]["status"] == "failed", lines
        assert "no answer within 0.2 s" in str(lines[0]["error"])
    else:
        assert [r["status"] for r in lines] == ["ok"], lines
        failed = [r for r in trials(run.run_dir) if r["status"] == "failed"]
        # every failure is the stall's: a trial whose drop of the start edge the stall
        # swallowed leaves the motor on start = 1, and the next trial drops it first, so
        # that its own start = 1 is a rising edge (docs/safety.md, "During a trial")
        assert failed and all("no answer within 0.2 s" in r["error"] for r in failed), failed


@pytest.mark.timeout(120)
@pytest.mark.parametrize("how", ["outage", "stall"])
@pytest.mark.parametrize("kind", KINDS)
def test_past_the_restore_window_every_channel_is_named(tmp_path: Path, kind: str,
                                                        how: str) -> None:
    """The link never comes back within the restore window (2 s): the run ends on its
    failed trial (max_failures 1) with exit 5, and names every written channel: none was
    put back, as the machine shows from its side."""
    with machine(kind, tmp_path) as m, ModbusProxy(("127.0.0.1", m.port)) as proxy:
        run = start(m, tmp_path, proxy, max_failures=1, restore_window=WINDOW)
        if how == "outage":
            proxy.go_down()
        else:
            proxy.stalled.set()
        code = run.finish(120)
        not_put_back = m.not_at_before()
    assert code == 5, run.stderr
    last = run.last_line()
    assert last.startswith("carlatune: error: 1 trial in a row failed"), run.stderr
    assert f"within the {WINDOW} s restore window (" in last
    assert named_not_put_back(last) == m.written
    lines = restores(run.run_dir)
    assert len(lines) >= 2 and all(r["status"] == "failed" for r in lines)
    assert lines[-1]["not_put_back"] == m.written
    # the first channel put back (the stroke, the gains) still holds a trial's value
    assert m.written[0] in not_put_back


class Refuse:
    """A proxy rule: once armed, the restore's write of ``channel``'s value from before the
    run reaches the device as a value outside the channel's limits, which it refuses
    (Modbus exception 3) and does not apply."""

    def __init__(self, m: Machine, channel: str, outside: float) -> None:
        self.machine, self.channel, self.outside = m, channel, outside
        self.armed = False
        self.refused = 0

    def __call__(self, pdu: bytes) -> str | bytes:
        value = self.machine.writes(pdu).get(self.channel)
        if not self.armed or value is None or not close(value, self.machine.before[
                self.channel]):
            return FORWARD
        self.refused += 1
        return self.machine.replace(pdu, self.channel, self.outside)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("kind", KINDS)
def test_past_the_restore_window_only_the_channel_not_put_back_is_named(
        tmp_path: Path, kind: str) -> None:
    """The device refuses every restore write of one channel (the served motor's start
    edge, the drive's set-point), and takes the others: the line names that channel alone,
    and the machine holds every other one at its value from before the run."""
    with machine(kind, tmp_path) as m:
        channel = m.written[-1]
        rule = Refuse(m, channel, 5.0 if kind == "served" else 500.0)
        with ModbusProxy(("127.0.0.1", m.port), rule) as proxy:
            run = start(m, tmp_path, proxy, restore_window=WINDOW)
            rule.armed = True
            run.signal(signal.SIGINT)
            code = run.finish(120)
            wrong = m.not_at_before()
    assert code == 5, run.stderr
    last = run.last_line()
    assert last.startswith("carlatune: error: interrupted by SIGINT; and the values from "
                           f"before the run could not be put back on {channel} within the "
                           f"{WINDOW} s restore window ("), run.stderr
    assert "Modbus exception 3" in last
    assert named_not_put_back(last) == [channel]
    lines = restores(run.run_dir)
    # one refused write per restore attempt, and one more when the signal cut a trial short
    # after its start edge: the trial drops the edge itself on its way out
    assert len(lines) >= 2 and len(lines) <= rule.refused <= len(lines) + 1
    assert all(r["status"] == "failed" and r["not_put_back"] == [channel] for r in lines)
    assert set(wrong) <= {channel}  # every other written channel is back
