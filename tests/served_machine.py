"""The served linear motor as an operator sees it, with a plain pymodbus client (not the
driver under test): set its stroke before a run, read what it holds after. And a run in
its own process whose stderr can be waited on line by line."""

from __future__ import annotations

import struct
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import yaml
from pymodbus.client import ModbusTcpClient

from tests.served import cli, env

#: holding registers of profiles/maps/linear-motor.modbus.yaml (float32, big-endian)
STROKE, START = 0, 2


def _words(x: float) -> list[int]:
    return list(struct.unpack(">HH", struct.pack(">f", x)))


def _value(words: list[int]) -> float:
    value: float = struct.unpack(">f", struct.pack(">HH", *words))[0]
    return value


@contextmanager
def operator(url: str) -> Iterator[ModbusTcpClient]:
    host, port = url.removeprefix("tcp://").rsplit(":", 1)
    client = ModbusTcpClient(host, port=int(port), timeout=2, retries=1)
    assert client.connect(), f"no served machine at {url}"
    try:
        yield client
    finally:
        client.close()


def set_stroke(url: str, stroke: float) -> None:
    with operator(url) as c:
        assert not c.write_registers(STROKE, _words(stroke), device_id=1).isError()


def held(url: str) -> dict[str, float]:
    """What the served machine holds on the channels a run writes, rounded as float32."""
    with operator(url) as c:
        r = c.read_holding_registers(STROKE, count=4, device_id=1)
        assert not r.isError()
        words = list(r.registers)
    return {"stroke": round(_value(words[0:2]), 6), "start": round(_value(words[2:4]), 6)}


def edit(profile: Path, **sections: dict[str, Any]) -> Path:
    """Merge keys into sections of a profile copy (``safety={...}``), or into a parameter
    (``stroke={"max_step": ...}``)."""
    data = yaml.safe_load(profile.read_text())
    for name, keys in sections.items():
        target = data["parameters"][name] if name in data["parameters"] else \
            data.setdefault(name, {})
        target.update(keys)
    profile.write_text(yaml.safe_dump(data, sort_keys=False))
    return profile


class Run:
    """``carlatune run PROFILE --yes --quiet ...`` in its own process; stderr is read as
    it comes, so a test can wait for a line."""

    def __init__(self, profile: Path, run_dir: Path, *extra: str) -> None:
        self.run_dir = run_dir
        self.proc = subprocess.Popen(
            cli("run", str(profile), "--yes", "--quiet", "--trials", "500", "--out",
                str(run_dir), *extra),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env())
        self.lines: list[str] = []
        self._changed = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            with self._changed:
                self.lines.append(line.rstrip("\n"))
                self._changed.notify_all()

    @property
    def stderr(self) -> str:
        with self._changed:
            return "\n".join(self.lines)

    def wait_for_line(self, text: str, limit: float = 60) -> None:
        deadline = time.monotonic() + limit
        with self._changed:
            while not any(text in line for line in self.lines):
                if self.proc.poll() is not None and not self._reader.is_alive():
                    pytest.fail(f"the run ended before saying {text!r}:\n{self.stderr}")
                if not self._changed.wait(min(0.1, max(deadline - time.monotonic(), 0))) \
                        and time.monotonic() > deadline:
                    pytest.fail(f"the run did not say {text!r} within {limit} s:\n"
                                f"{self.stderr}")

    def journal_lines(self) -> int:
        path = self.run_dir / "journal.jsonl"
        return len(path.read_text().splitlines()) if path.is_file() else 0

    def wait_for_journal(self, n: int, limit: float = 60) -> None:
        deadline = time.monotonic() + limit
        while self.journal_lines() < n:
            if self.proc.poll() is not None:
                pytest.fail(f"the run ended before journaling {n} lines:\n{self.stderr}")
            if time.monotonic() > deadline:
                pytest.fail(f"the run did not journal {n} lines within {limit} s")
            time.sleep(0.02)

    def signal(self, signum: int) -> None:
        self.proc.send_signal(signum)

    def finish(self, limit: float = 90) -> int:
        try:
            self.proc.wait(limit)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)
            pytest.fail(f"the run did not end within {limit} s:\n{self.stderr}")
        self._reader.join(10)
        return self.proc.returncode

    def last_line(self) -> str:
        with self._changed:
            return self.lines[-1] if self.lines else ""
