"""Running the real command line in a subprocess, with the test plants registered."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent

BOOT = ("import sys; sys.path.insert(0, {root!r}); "
        "from carlatune.drivers.sim.plant import register_plant; "
        "register_plant('toy-lag', 'tests.toys:LagPlant'); "
        "from carlatune.cli import main; sys.argv[0] = 'carlatune'; main()")


def command(*args: str, plant: str = "tests.toys:LagPlant") -> list[str]:
    return [sys.executable, "-c", BOOT.format(root=str(ROOT)).replace(
        "tests.toys:LagPlant", plant), *args]


def carlatune(*args: str, **kw: Any) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run(command(*args), capture_output=True, text=True, env=env,
                          timeout=120, **kw)


def popen(*args: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(command(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)


def popen_held(journal: Path, lines: int, steps: int, *args: str
               ) -> tuple[subprocess.Popen[str], Path]:
    """``popen(*args)`` with toy-lag a ``tests.toys.HeldLagPlant``: the process stops dead
    at the ``steps``-th plant step once ``journal`` has ``lines`` lines; also returns the
    file that says it got there (see :func:`kill_when_held`)."""
    from tests.toys import HOLD

    flag = journal.parent.parent / f"held-{journal.parent.name}-{lines}-{steps}"
    flag.unlink(missing_ok=True)
    hold = {"journal": str(journal), "lines": lines, "steps": steps, "flag": str(flag)}
    env = {**os.environ, "PYTHONUNBUFFERED": "1", HOLD: json.dumps(hold)}
    proc = subprocess.Popen(command(*args, plant="tests.toys:HeldLagPlant"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    return proc, flag


def kill_when_held(proc: subprocess.Popen[str], flag: Path, limit: float = 120.0) -> int:
    """SIGKILL ``proc`` once it holds (``flag`` written); returns the journal lines it had
    then. Fails the test if the run ends first, or holds nowhere within ``limit`` seconds
    (a bound only a hung run reaches)."""
    import pytest

    deadline = time.monotonic() + limit
    try:
        while not flag.exists():
            if proc.poll() is not None:
                pytest.fail(f"the run ended (exit {proc.returncode}) before it got to its "
                            f"hold: {proc.communicate()[1][-2000:]}")
            if time.monotonic() > deadline:
                pytest.fail(f"the run did not get to its hold within {limit:g} s: it hangs")
            time.sleep(0.005)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate()
    return int(flag.read_text())


def in_terminal(*args: str, typed: str) -> subprocess.CompletedProcess[str]:
    """``carlatune(*args)`` with its stdin a terminal (a pty) on which ``typed`` is typed, as
    an operator answering a prompt; stdout and stderr are captured apart."""
    import pty

    controller, terminal = pty.openpty()
    try:
        os.write(controller, typed.encode())
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        return subprocess.run(command(*args), stdin=terminal, capture_output=True, text=True,
                              env=env, timeout=120)
    finally:
        os.close(terminal)
        os.close(controller)
