"""A bounded soak: a few hundred fast trials of ``carlatune run`` against a served machine
through a Modbus TCP proxy that drops or delays replies at random (seeded). No hang, no
lost trial, every failed trial journaled with its error, the baseline restored.

The proxy faults only the replies to input-register reads (the samples of a trial), after a
clean warm-up that lets the baseline trial complete; writes and holding-register reads (the
restore's read-back) pass untouched, so the run's end is deterministic while its trials
meet timeouts, reconnections and retries.
"""

from __future__ import annotations

import json
import random
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from tests.served import cli, env, journal, serving
from tests.toy_plant import NAME, free_port, toy_maps, toy_profile

pytestmark = pytest.mark.slow

TRIALS = 200
TOY = Path(__file__).resolve().parent / "toy_plant.py"
READ_INPUT = 4  # Modbus function code

class FaultyProxy:
    """Forwards Modbus TCP between a client and a server; drops or delays a seeded random
    share of the server's replies to input-register reads."""

    def __init__(self, upstream: tuple[str, int], *, seed: int, drop: float, delay: float,
                 warm_up: int) -> None:
        self.upstream = upstream
        self.rng = random.Random(seed)
        self.drop, self.delay, self.warm_up = drop, delay, warm_up
        self.lock = threading.Lock()
        self.replies = self.dropped = self.delayed = 0
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.listener.settimeout(0.05)
        self.port = self.listener.getsockname()[1]
        self.stop = threading.Event()
        self.threads: list[threading.Thread] = []

    def __enter__(self) -> FaultyProxy:
        self._spawn(self._accept)
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(5)
        self.listener.close()

    def _spawn(self, target: object, *args: object) -> None:
        assert callable(target)
        t = threading.Thread(target=target, args=args, daemon=True)
        self.threads.append(t)
        t.start()

    def _accept(self) -> None:
        while not self.stop.is_set():
            try:
                client = self.listener.accept()[0]
            except TimeoutError:
                continue
            server = socket.create_connection(self.upstream, timeout=5)
            for s in (client, server):
                s.settimeout(0.05)
            self._spawn(self._requests, client, server)
            self._spawn(self._replies, server, client)

    def _pump(self, src: socket.socket, n: int) -> bytes | None:
        data = b""
        while len(data) < n and not self.stop.is_set():
            try:
                chunk = src.recv(n - len(data))
            except TimeoutError:
                continue
            except OSError:
                return None
            if not chunk:
                return None
            data += chunk
        return data if len(data) == n else None

    def _requests(self, client: socket.socket, server: socket.socket) -> None:
        with client, server:
            while (frame := self._frame(client)) is not None:
                try:
                    server.sendall(frame)
                except OSError:
                    return

    def _frame(self, src: socket.socket) -> bytes | None:
        head = self._pump(src, 7)  # MBAP header: transaction, protocol, length, unit
        if head is None:
            return None
        body = self._pump(src, struct.unpack(">H", head[4:6])[0] - 1)
        return None if body is None else head + body

    def _replies(self, server: socket.socket, client: socket.socket) -> None:
        while (frame := self._frame(server)) is not None:
            wait = 0.0
            if frame[7] == READ_INPUT:
                with self.lock:
                    self.replies += 1
                    draw = self.rng.random()
                    if self.replies > self.warm_up and draw < self.drop:
                        self.dropped += 1
                        continue
                    if self.replies > self.warm_up and draw < self.drop + self.delay:
                        self.delayed += 1
                        wait = self.rng.uniform(0.01, 0.2)  # some beyond the timeout
            if wait:
                time.sleep(wait)
            try:
                client.sendall(frame)
            except OSError:
                return


@pytest.mark.timeout(150)
def test_soak_through_a_proxy_that_drops_and_delays_replies(tmp_path: Path) -> None:
    toy_maps(tmp_path)
    port = free_port()
    with serving(NAME, "--modbus", f"tcp://127.0.0.1:{port}", "--time-scale", "20",
                 program=[sys.executable, str(TOY)], log=tmp_path / "serve.log"), \
            FaultyProxy(("127.0.0.1", port), seed=11, drop=0.03, delay=0.03,
                        warm_up=60) as proxy:
        profile = tmp_path / "soak.yaml"
        profile.write_text(toy_profile(
            "toy-soak", {"modbus": {"map": str(tmp_path / f"{NAME}.modbus.yaml"),
                                    "url": f"tcp://127.0.0.1:{proxy.port}", "timeout": 0.05,
                                    "retries": 1, "backoff": 0.01, "time_scale": 20}},
            reward={"failed": -10.0}, stop={"trials": TRIALS},
            # time scale 20: 400 readings a wall second, which a link falls behind
            safety={"max_failures": 20, "sample_lag": None}))
        try:
            out = subprocess.run(cli("run", str(profile), "--yes", "--json", "--quiet",
                                     "--out", str(tmp_path / "run")),
                                 capture_output=True, text=True, env=env(), timeout=100)
        except subprocess.TimeoutExpired as err:  # a bound only a hung run reaches
            pytest.fail(f"the soak run hangs: no end after {err.timeout:g} s")
    assert out.returncode == 0, out.stderr[-2000:]
    assert proxy.dropped > 0 and proxy.delayed > 0

    lines = journal(tmp_path / "run")
    kinds = [r["kind"] for r in lines]
    assert kinds == ["before", "baseline", *["learn"] * TRIALS, "verify", "restore"]
    trials = [r for r in lines if r["kind"] not in ("before", "restore")]
    assert [r["index"] for r in trials] == list(range(len(trials)))
    learn = [r for r in trials if r["kind"] == "learn"]
    assert [r["trial"] for r in learn] == list(range(1, TRIALS + 1))
    assert trials[0]["status"] == "ok"
    failed = [r for r in learn if r["status"] != "ok"]
    assert failed, "the proxy's faults never failed a trial: the soak tested nothing"
    for r in failed:
        assert r["status"] == "failed"
        # a dropped reply times out; a delayed one can make the loop miss the whole trial
        assert ("no answer within 0.05 s (2 attempts)" in r["error"]
                or "its readings came too late to see this trial" in r["error"]), r["error"]
        assert r["measured_reward"] is None and r["reward"] == -10.0
    for r in learn:
        if r["status"] == "ok":
            assert r["reward"] == r["measured_reward"] and r["reward"] <= 0.0
    # the learner heard every trial exactly once (its checkpoint counts them)
    checkpoint = json.loads((tmp_path / "run" / "checkpoint.json").read_text())
    assert checkpoint["told"] == TRIALS
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["failed"] == len(failed) and result["trials"] == TRIALS
    restore = lines[-1]
    assert restore["status"] == "ok" and restore["verified"] is True
    # put back: what the served machine held before the run, as read then
    assert restore["written"] == dict(lines[0]["values"])
    assert set(lines[0]["read"]) == set(restore["written"])
    assert yaml.safe_load((tmp_path / "run" / "gains.yaml").read_text())
