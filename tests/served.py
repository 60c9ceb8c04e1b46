"""Helpers of the end-to-end, fault and soak tests: ``carlatune serve`` and ``carlatune run``
in separate processes, copies of a shipped field-bus profile pointed at a test's address."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
PROFILES = ROOT / "profiles"
SOCAT = shutil.which("socat")


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "carlatune", *args]


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONUNBUFFERED": "1"}


@contextmanager
def serving(machine: str, *args: str, log: Path, program: list[str] | None = None
            ) -> Iterator[subprocess.Popen[str]]:
    """``carlatune serve MACHINE ARGS`` until the block ends (``program``: another command
    line, e.g. one with a test plant registered); fails the test if it does not start."""
    command = [*(program or cli()), "serve", machine, *args]
    with log.open("w") as err:
        proc = subprocess.Popen(command, stdout=subprocess.PIPE,
                                stderr=err, text=True, env=env())
        try:
            assert proc.stdout is not None
            line = proc.stdout.readline()
            if not line.startswith("serving"):
                proc.kill()
                proc.wait(10)
                pytest.fail(f"serve did not start: {line}{log.read_text()}")
            yield proc
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(10)


def profile_copy(shipped: str, directory: Path, **driver: Any) -> Path:
    """A copy of ``profiles/<shipped>.yaml`` in ``directory`` whose driver section gets the
    given keys (an address, a time scale), its map named by absolute path. Under a time
    scale the copy does not stop trials whose sampling falls behind (``safety.sample_lag:
    null``): a 25 Hz profile at time scale 20 asks 500 readings a wall second, which a
    loaded computer's link does not keep up with; tests/test_sample_lag.py tests the
    limit at a real rate."""
    data = yaml.safe_load((PROFILES / f"{shipped}.yaml").read_text())
    ((_kind, section),) = data["driver"].items()
    section["map"] = str(PROFILES / section["map"])
    section.update(driver)
    if driver.get("time_scale", 1.0) != 1.0:
        data.setdefault("safety", {}).setdefault("sample_lag", None)
    path = directory / f"{shipped}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cli(*args), capture_output=True, text=True, env=env(),
                          timeout=timeout)


def journal(run_dir: Path) -> list[dict[str, Any]]:
    lines = (run_dir / "journal.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines]


def summary(out: subprocess.CompletedProcess[str]) -> dict[str, Any]:
    """The ``--json`` line of a run (its last line on stdout)."""
    last = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else "{}"
    result: dict[str, Any] = json.loads(last)
    return result


@contextmanager
def pty_pair(directory: Path) -> Iterator[tuple[Path, Path]]:
    """Two linked ptys (socat), for Modbus RTU with no serial hardware."""
    assert SOCAT is not None
    a, b = directory / "ttyA", directory / "ttyB"
    proc = subprocess.Popen([SOCAT, f"pty,raw,echo=0,link={a}", f"pty,raw,echo=0,link={b}"],
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 5
        while not (a.exists() and b.exists()):
            if time.monotonic() > deadline or proc.poll() is not None:
                pytest.fail("socat made no pty pair")
            time.sleep(0.01)
        yield a, b
    finally:
        proc.terminate()
        proc.wait(5)
