"""The fault suite's signals (issue 19; docs/safety.md, "Signals"): SIGINT, SIGTERM, SIGHUP
and SIGQUIT sent to ``carlatune run`` at instants drawn once from a seeded generator
(:data:`INSTANTS`: the same on every run of the suite), once, or twice with the second
during the restore, against the served linear motor and the third-party tank drive
(tests/fault_machines.py), through a proxy. An instant counts from the moment the run has
journaled what the machine held (its first write comes right after): it lands in a ramp,
a settle, a start edge, a trial's sampling or between trials, wherever the run is then.

For the second signal to land in the restore whatever the first interrupted, the proxy
holds every answer back from the first signal on (0.25 s each, within the driver's 1 s
timeout): the restore's few requests then take a second or more, as on a slow link.

Each case ends with every written channel at its value from before the run, read from the
server's side, and with exit 130 and the line saying so, or exit 5 and the line naming the
channels the restore could not put back (none other may then be off)."""

from __future__ import annotations

import random
import signal
import time
from pathlib import Path

import pytest

from carlatune.signals import TERMINATING
from tests.fault_machines import KINDS, PUT_BACK, machine, named_not_put_back, restores
from tests.modbus_proxy import ModbusProxy
from tests.served_machine import Run

pytestmark = pytest.mark.slow
SEED = 19
LINK = {"timeout": 1.0, "retries": 1, "backoff": 0.05}
SLOW_ANSWERS = 0.25
#: (machine, signal, how many times): every combination once
COMBINATIONS = [(k, s, n) for k in KINDS for s in TERMINATING for n in (1, 2)]
#: the seconds after the ``before`` line at which the first signal is sent, and after the
#: restore's first line at which the second is, drawn once with SEED
_draw = random.Random(SEED)
INSTANTS = [(round(_draw.uniform(0.0, 4.0), 2), round(_draw.uniform(0.0, 0.3), 2))
            for _ in COMBINATIONS]
CASES = [pytest.param(k, s, n, at, then, id=f"{k}-{s}-{'twice' if n == 2 else 'once'}-"
                                            f"at{at:g}s")
         for (k, s, n), (at, then) in zip(COMBINATIONS, INSTANTS, strict=True)]


@pytest.mark.timeout(150)
@pytest.mark.parametrize(("kind", "name", "times", "at", "then"), CASES)
def test_a_signal_at_a_random_instant(tmp_path: Path, kind: str, name: str, times: int,
                                      at: float, then: float) -> None:
    sig = signal.Signals[name]
    with machine(kind, tmp_path) as m, ModbusProxy(("127.0.0.1", m.port)) as proxy:
        run = Run(m.profile(proxy.url, driver=LINK), tmp_path / "run")
        run.wait_for_journal(1)  # what the machine held: from now on the run writes
        time.sleep(at)
        if times == 2:
            proxy.delay = SLOW_ANSWERS
        run.signal(sig)
        if times == 2:
            run.wait_for_line(f"interrupted by {name}: putting back the values from before "
                              "the run")
            time.sleep(then)
            assert run.proc.poll() is None, "the restore was over before the second signal"
            run.signal(sig)
        code = run.finish(120)
        wrong = m.not_at_before()
    last = run.last_line()
    assert f"interrupted by {name}: putting back the values from before the run" in \
        run.stderr
    if times == 2:
        assert f"carlatune: {name} during the restore: finishing the restore first" in \
            run.stderr
    assert "Traceback" not in run.stderr, run.stderr
    lines = restores(run.run_dir)
    if code == 5:  # the restore failed: the line says so, and names what to check
        assert last.startswith(f"carlatune: error: interrupted by {name}; and the values "
                               "from before the run could not be put back on "), run.stderr
        assert set(wrong) <= set(named_not_put_back(last)), (wrong, last)
        assert lines[-1]["status"] == "failed"
        return
    assert code == 130, run.stderr
    assert last == f"carlatune: interrupted by {name}; {PUT_BACK}", run.stderr
    assert wrong == [], m.held()
    assert lines[-1]["status"] == "ok" and lines[-1]["verified"] is True, lines
    assert len(lines) == 1, lines  # a second signal cut no attempt short
