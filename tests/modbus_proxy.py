"""A Modbus TCP proxy for fault tests that must hit one chosen request: a rule sees each
request's PDU and lets it through, lets it through and drops its reply (the device acted,
its answer is lost), or replaces it (the device is sent something else); and a slow link,
every reply held back for a while."""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections.abc import Callable
from typing import Final

FORWARD: Final = "forward"
DROP_REPLY: Final = "drop-reply"

#: a rule: request PDU -> FORWARD, DROP_REPLY, or the PDU to send instead
Rule = Callable[[bytes], str | bytes]


def forward(pdu: bytes) -> str:
    """The rule that lets every request through."""
    return FORWARD


class ModbusProxy:
    """``delay``: seconds each reply is held before it goes on (a slow link)."""

    def __init__(self, upstream: tuple[str, int], rule: Rule = forward, *,
                 delay: float = 0.0) -> None:
        self.upstream = upstream
        self.rule = rule
        self.delay = delay
        self.replies = 0
        self.lock = threading.Lock()
        self.dropped = 0
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.listener.settimeout(0.05)
        self.url = f"tcp://127.0.0.1:{self.listener.getsockname()[1]}"
        self.stop = threading.Event()
        self.threads: list[threading.Thread] = []

    def __enter__(self) -> ModbusProxy:
        self._spawn(self._accept)
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(5)
        self.listener.close()

    def _spawn(self, target: Callable[..., None], *args: object) -> None:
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
            lost: set[int] = set()  # transaction ids whose replies are dropped
            self._spawn(self._requests, client, server, lost)
            self._spawn(self._replies, server, client, lost)

    def _read(self, src: socket.socket, n: int) -> bytes | None:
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

    def _frame(self, src: socket.socket) -> bytes | None:
        head = self._read(src, 7)  # MBAP header: transaction, protocol, length, unit
        if head is None:
            return None
        body = self._read(src, struct.unpack(">H", head[4:6])[0] - 1)
        return None if body is None else head + body

    def _requests(self, client: socket.socket, server: socket.socket, lost: set[int]) -> None:
        with client, server:
            while (frame := self._frame(client)) is not None:
                action = self.rule(frame[7:])
                if action == DROP_REPLY:
                    with self.lock:
                        lost.add(int.from_bytes(frame[0:2], "big"))
                elif isinstance(action, bytes):
                    frame = frame[0:4] + struct.pack(">H", len(action) + 1) + frame[6:7] + action
                try:
                    server.sendall(frame)
                except OSError:
                    return

    def _replies(self, server: socket.socket, client: socket.socket, lost: set[int]) -> None:
        while (frame := self._frame(server)) is not None:
            tid = int.from_bytes(frame[0:2], "big")
            with self.lock:
                if tid in lost:
                    lost.discard(tid)
                    self.dropped += 1
                    continue
            if self.delay:
                time.sleep(self.delay)
            with self.lock:
                self.replies += 1
            try:
                client.sendall(frame)
            except OSError:
                return


def float_write(pdu: bytes) -> tuple[int, float] | None:
    """(address, value) of a write-multiple-registers request of one float32 (big-endian
    words, as the shipped maps), else None."""
    if len(pdu) != 10 or pdu[0] != 16 or struct.unpack(">H", pdu[3:5])[0] != 2:
        return None
    value: float = struct.unpack(">f", pdu[6:10])[0]
    return struct.unpack(">H", pdu[1:3])[0], value


def with_float(pdu: bytes, value: float) -> bytes:
    """The same request, writing ``value`` instead."""
    return pdu[:6] + struct.pack(">f", value)
