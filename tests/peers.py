"""A Modbus TCP peer that misbehaves and counts what reaches it: the connections a driver
opens and the requests it sends. Fault tests count attempts there instead of timing them."""

from __future__ import annotations

import socket
import struct
import threading
import time

import pytest

MBAP = 7  # transaction id, protocol id, length, unit id


class SilentPeer:
    """Accepts every connection and reads every request; answers nothing, or ``answer``
    (bytes that are no Modbus frame) to each request. Use as a context manager."""

    def __init__(self, answer: bytes | None = None) -> None:
        self.answer = answer
        self.connections = 0
        self.requests: list[bytes] = []  # each request as received: MBAP header and PDU
        self._listener = socket.create_server(("127.0.0.1", 0))
        self._listener.settimeout(0.05)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._readers: list[threading.Thread] = []
        self._conns: list[socket.socket] = []
        self._acceptor = threading.Thread(target=self._accept, daemon=True)
        self._marker: tuple[str, int] | None = None
        self._marker_seen = threading.Event()

    @property
    def url(self) -> str:
        return f"tcp://127.0.0.1:{self._listener.getsockname()[1]}"

    def __enter__(self) -> SilentPeer:
        self._acceptor.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._acceptor.join(5)
        for t in list(self._readers):
            t.join(5)
        for c in self._conns:
            c.close()
        self._listener.close()

    def wait_until_hung_up(self, limit: float = 10.0) -> None:
        """Until every connection the client opened is accepted and closed by the client
        (then the counts are final); fails the test if that takes ``limit`` seconds, which
        only a hung client reaches."""
        deadline = time.monotonic() + limit
        # a connection of our own, behind the client's in the accept queue (FIFO): once it
        # is accepted, so are all of the client's
        with socket.socket() as marker:
            marker.bind(("127.0.0.1", 0))
            self._marker = marker.getsockname()
            marker.connect(self._listener.getsockname())
            if not self._marker_seen.wait(limit):
                pytest.fail(f"{self.url} accepted no connection within {limit:g} s")
        for t in list(self._readers):
            t.join(max(deadline - time.monotonic(), 0.0))
            if t.is_alive():
                pytest.fail(f"the client still holds a connection to {self.url} after "
                            f"{limit:g} s")

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, addr = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            if addr == self._marker:
                conn.close()
                self._marker_seen.set()
                continue
            with self._lock:
                self.connections += 1
                self._conns.append(conn)
            reader = threading.Thread(target=self._read, args=(conn,), daemon=True)
            self._readers.append(reader)
            reader.start()

    def _read(self, conn: socket.socket) -> None:
        conn.settimeout(0.05)
        buf = b""
        while not self._stop.is_set():
            try:
                chunk = conn.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            if not chunk:  # the client hung up
                return
            buf += chunk
            while len(buf) >= MBAP and len(buf) >= 6 + struct.unpack(">H", buf[4:6])[0]:
                size = 6 + struct.unpack(">H", buf[4:6])[0]
                frame, buf = buf[:size], buf[size:]
                with self._lock:
                    self.requests.append(frame)
                if self.answer is not None:
                    try:
                        conn.sendall(self.answer)
                    except OSError:
                        return
