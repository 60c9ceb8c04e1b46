"""The fault suite's lost answers (issue 19): the device applies a write and its answer is
lost (a proxy drops it: tests/modbus_proxy.py), for each kind of write a run makes: a
learning trial's parameter set (function 16; the drive's three gains in one request), the
excitation's set-point step, the trial's start edge, an abort write, the restore's first
write. With no retry (``retries: 0``) the write is a failure and is told as one; with one
retry the device gets it again and answers. Either way the account is what the machine
holds: a restore is verified only once read back, and every written channel ends at its
value from before the run, read from the server's side."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from tests.fault_machines import Machine, TankDrive, close, machine, restores, trials
from tests.modbus_proxy import DROP_REPLY, FORWARD, ModbusProxy
from tests.served_machine import Run

pytestmark = pytest.mark.slow
TIMEOUT = 0.5
#: the drive's abort write: its set-point to a level of its own (no trial writes 40)
ABORT_SP = 40.0
#: (machine, the write whose answer is lost): each kind on the machine that makes it
CASES = [("served", "set"), ("thirdparty", "set"), ("thirdparty", "excitation"),
         ("served", "start"), ("thirdparty", "abort"), ("served", "restore"),
         ("thirdparty", "restore")]
#: the channel each kind of write names in its error
CHANNEL = {("served", "set"): "stroke", ("thirdparty", "set"): "kp",
           ("thirdparty", "excitation"): "sp", ("served", "start"): "start",
           ("thirdparty", "abort"): "sp", ("served", "restore"): "stroke",
           ("thirdparty", "restore"): "kp"}


class LoseAnswer:
    """Drops the answer to the first request of one kind of write (the device applies it)."""

    def __init__(self, m: Machine, what: str) -> None:
        self.machine, self.what = m, what
        self.seen: dict[str, int] = {}

    def _is(self, values: dict[str, float]) -> bool:
        m, what = self.machine, self.what
        first = m.written[0]
        if what == "restore":
            return first in values and close(values[first], m.before[first])
        if what == "set":  # a learning trial's: neither the baseline nor the operator's
            baseline = {"served": 0.5, "thirdparty": 1.0}[m.kind]
            return first in values and not close(values[first], baseline) and \
                not close(values[first], m.before[first])
        if what == "excitation":  # the second sp = 60: the first learning trial's step
            return self._count("sp", values, 60.0) == 2
        if what == "start":  # the second rising edge: the first learning trial's
            return self._count("start", values, 1.0) == 2
        return self._count("sp", values, ABORT_SP) == 1  # the abort write

    def _count(self, channel: str, values: dict[str, float], value: float) -> int:
        if channel not in values or not close(values[channel], value):
            return 0
        self.seen[channel] = self.seen.get(channel, 0) + 1
        return self.seen[channel]

    def __call__(self, pdu: bytes) -> str | bytes:
        values = self.machine.writes(pdu)
        if values and not self.seen.get("lost") and self._is(values):
            self.seen["lost"] = 1
            return DROP_REPLY
        return FORWARD


def profile(m: Machine, url: str, retries: int, what: str) -> Path:
    driver = {"timeout": TIMEOUT, "retries": retries, "backoff": 0.05}
    safety: dict[str, Any] = {"max_failures": 5}
    if what == "abort":
        safety["abort_writes"] = {"sp": ABORT_SP}
    return m.profile(url, driver=driver, safety=safety)


@pytest.mark.timeout(180)
@pytest.mark.parametrize("retries", [0, 1])
@pytest.mark.parametrize(("kind", "what"), CASES, ids=[f"{k}-{w}" for k, w in CASES])
def test_a_lost_answer_is_told_as_it_is(tmp_path: Path, kind: str, what: str,
                                        retries: int) -> None:
    with machine(kind, tmp_path) as m:
        rule = LoseAnswer(m, what)
        with ModbusProxy(("127.0.0.1", m.port), rule) as proxy:
            run = Run(profile(m, proxy.url, retries, what), tmp_path / "run", "--json",
                      "--trials", "3")
            if what == "abort":  # the level transmitter fails high after the baseline
                assert isinstance(m, TankDrive)
                run.wait_for_journal(2)
                m.drive.sensor_offset = 100.0
                run.wait_for_line("aborted: signal 'pv'")
                m.drive.sensor_offset = 0.0
            code = run.finish(150)
            wrong = m.not_at_before()
        assert run.proc.stdout is not None
        out = run.proc.stdout.read()
    assert proxy.dropped == 1, run.stderr  # the device applied it; its answer was lost
    assert code == 0, run.stderr
    assert wrong == [], m.held()
    result = json.loads(out.strip().splitlines()[-1])  # the --json summary
    assert result["restored"] is True and result["not_put_back"] == []
    lines = restores(run.run_dir)
    assert lines[-1]["status"] == "ok" and lines[-1]["verified"] is True
    lost = f"no answer within {TIMEOUT:g} s"
    channel = f"to '{CHANNEL[kind, what]}'"
    if what == "restore":
        if retries:  # the driver's own retry: one attempt, read back
            assert [(r["attempt"], r["status"]) for r in lines] == [(1, "ok")]
        else:  # that attempt failed, as it is told; the next one read back right
            assert [(r["attempt"], r["status"], r["verified"]) for r in lines] == [
                (1, "failed", False), (2, "ok", True)]
            assert lost in str(lines[0]["error"]) and channel in str(lines[0]["error"])
        return
    assert [r["status"] for r in lines] == ["ok"]
    told = [t for t in trials(run.run_dir) if lost in str(t["error"])]
    if retries:
        assert told == [], told  # sent again and answered: the trial was what it said
        return
    assert len(told) == 1, trials(run.run_dir)
    assert channel in told[0]["error"], told[0]["error"]
    if what == "abort":
        assert told[0]["status"] == "aborted"
        assert "; then the abort writes failed: " in told[0]["error"]
    else:
        assert told[0]["status"] == "failed"
        after = trials(run.run_dir)[told[0]["index"] + 1]
        assert after["status"] == "ok", after  # the machine was left fit for the next

