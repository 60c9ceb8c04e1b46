"""A Modbus TCP proxy for fault tests that must hit one chosen request: a rule sees each
request's PDU and lets it through, lets it through and drops its reply (the device acted,
its answer is lost), or replaces it (the device is sent something else); a slow link,
every reply held back for a while; an outage (:meth:`ModbusProxy.go_down`: every
connection cut and new ones refused, as by a server that died, until
:meth:`ModbusProxy.come_back`); and a stall (:attr:`ModbusProxy.stalled`: connections
are accepted and requests read, but none reaches the device or is answered)."""

from __future__ import annotations

import contextlib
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
        #: requests swallowed by a stall, and connections cut or refused by an outage
        self.swallowed = 0
        self.cut = 0
        self.listener: socket.socket | None = self._listen(0)
        self.port: int = self.listener.getsockname()[1]
        self.url = f"tcp://127.0.0.1:{self.port}"
        self.stop = threading.Event()
        #: while set, requests are read and thrown away: the device never answers
        self.stalled = threading.Event()
        self.threads: list[threading.Thread] = []
        self._open: list[socket.socket] = []  # both ends of every live connection

    @staticmethod
    def _listen(port: int) -> socket.socket:
        listener = socket.create_server(("127.0.0.1", port))  # SO_REUSEADDR on POSIX
        listener.settimeout(0.05)
        return listener

    def __enter__(self) -> ModbusProxy:
        self._spawn(self._accept)
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(5)
        with self.lock:
            if self.listener is not None:
                self.listener.close()

    def go_down(self) -> None:
        """The start of an outage: the listening socket is closed (a connection is refused)
        and every live connection is cut, as when the server's process dies."""
        with self.lock:
            if self.listener is not None:
                self.listener.close()
                self.listener = None
            for s in self._open:
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)
                s.close()
            self.cut += len(self._open) // 2
            self._open.clear()

    def come_back(self) -> None:
        """The end of an outage: connections are accepted again, on the same port."""
        with self.lock:
            if self.listener is None:
                self.listener = self._listen(self.port)

    def _spawn(self, target: Callable[..., None], *args: object) -> None:
        t = threading.Thread(target=target, args=args, daemon=True)
        self.threads.append(t)
        t.start()

    def _accept(self) -> None:
        while not self.stop.is_set():
            with self.lock:
                listener = self.listener
            if listener is None:  # an outage
                time.sleep(0.01)
                continue
            try:
                client = listener.accept()[0]
            except TimeoutError:
                continue
            except OSError:  # closed by go_down meanwhile
                continue
            try:
                server = socket.create_connection(self.upstream, timeout=5)
            except OSError:  # the server itself is down: so is the connection through us
                client.close()
                continue
            for s in (client, server):
                s.settimeout(0.05)
            with self.lock:
                self._open += [client, server]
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
        try:
            self._forward(client, server, lost)
        finally:
            with self.lock:
                self._open = [s for s in self._open if s not in (client, server)]
            client.close()
            server.close()

    def _forward(self, client: socket.socket, server: socket.socket, lost: set[int]) -> None:
        while (frame := self._frame(client)) is not None:
            if self.stalled.is_set():
                with self.lock:
                    self.swallowed += 1
                continue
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


def register_write(pdu: bytes) -> tuple[int, list[int]] | None:
    """(first address, words) of a request writing holding registers (function 6 or 16),
    else None; the words are decoded as each test's register map says."""
    if len(pdu) >= 5 and pdu[0] == 6:
        return struct.unpack(">H", pdu[1:3])[0], [struct.unpack(">H", pdu[3:5])[0]]
    if len(pdu) < 6 or pdu[0] != 16:
        return None
    address, count = struct.unpack(">HH", pdu[1:5])
    if len(pdu) != 6 + 2 * count:
        return None
    return address, list(struct.unpack(f">{count}H", pdu[6:]))
