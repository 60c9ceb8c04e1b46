"""The two machines of the fault suite (tests/test_faults_*.py), each behind a
:class:`~tests.modbus_proxy.ModbusProxy` where a test needs one:

- ``served``: ``carlatune serve linear-motor --modbus`` in a process of its own, at time
  scale 20; before the run the operator gives it a stroke of its own (0.7; the served
  default is 0), so a server started again holds 0.7 only if the restore wrote it there
  after the restart;
- ``thirdparty``: the tank drive of tests/thirdparty_drive.py (pymodbus' server API alone,
  float32 gains in CDAB order), in a thread of this process, with a state file: a drive
  stopped and started again on the same port keeps what was written to it last, the
  trial's gains, until the restore writes the operator's back.

What a machine holds is read from the server's side (a plain pymodbus client straight to
the served machine, the drive's own registers), never from carlatune's report.
"""

from __future__ import annotations

import math
import struct
from abc import ABC, abstractmethod
from collections.abc import Iterator, Mapping
from contextlib import AbstractContextManager, ExitStack, contextmanager
from pathlib import Path
from typing import Any, ClassVar

from tests.modbus_proxy import register_write
from tests.served import journal, profile_copy, serving
from tests.served_machine import edit, held, set_stroke
from tests.test_thirdparty_drive import tank_profile
from tests.thirdparty_drive import FLOATS, Drive, float_words, running, words_float
from tests.thirdparty_drive import OPERATOR as TANK_OPERATOR
from tests.toy_plant import free_port

KINDS = ("served", "thirdparty")
TIME_SCALE = 20.0
#: the last line of a run interrupted by a signal whose restore was read back whole
PUT_BACK = "values from before the run put back: yes, read back"


def close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6)


def restores(run_dir: Path) -> list[dict[str, Any]]:
    return [r for r in journal(run_dir) if r["kind"] == "restore"]


def trials(run_dir: Path) -> list[dict[str, Any]]:
    return [r for r in journal(run_dir) if r["kind"] in ("baseline", "learn", "verify")]


def named_not_put_back(line: str) -> list[str]:
    """The channels a failed restore's line names: '... could not be put back on A, B
    within the N s restore window ...'."""
    head = "could not be put back on "
    assert head in line, line
    return line.split(head, 1)[1].split(" within the ", 1)[0].split(", ")


class Machine(ABC):
    """A machine a fault case runs against: started and stopped on one port, what it
    holds read from its own side, a copy of its profile pointed at a url."""

    kind: str
    #: every channel the run writes, in put-back order, and what each held before the run
    before: ClassVar[dict[str, float]]

    def __init__(self, tmp_path: Path) -> None:
        self.tmp_path = tmp_path
        self.port = free_port()
        self.url = f"tcp://127.0.0.1:{self.port}"
        self.starts = 0
        #: what the serving context gave: the server's process, or the drive itself
        self.server: Any = None
        self._serving: ExitStack | None = None

    @property
    def written(self) -> list[str]:
        return list(self.before)

    def start(self) -> None:
        """Serve on the port (again, after :meth:`stop`: a server restarted on it)."""
        assert self._serving is None
        self._serving = ExitStack()
        self.server = self._serving.enter_context(self._serve())
        self.starts += 1
        if self.starts == 1:
            self._set_operator_values()

    def stop(self) -> None:
        """The server goes away: its connections are closed, its port refuses."""
        if self._serving is not None:
            self._kill()
            self._serving.close()
            self._serving = None

    def not_at_before(self) -> list[str]:
        """The written channels the machine does not hold at their values from before the
        run, read from its own side."""
        now = self.held()
        return [c for c, v in self.before.items() if not close(now[c], v)]

    @abstractmethod
    def _serve(self) -> AbstractContextManager[Any]: ...

    @abstractmethod
    def _kill(self) -> None:
        """Make the server's end abrupt where it can be (a process: SIGKILL)."""

    @abstractmethod
    def _set_operator_values(self) -> None:
        """What the operator set before the run, where it differs from a fresh start."""

    @abstractmethod
    def held(self) -> dict[str, float]:
        """What the machine holds on every written channel, from the server's side."""

    @abstractmethod
    def profile(self, url: str, *, driver: Mapping[str, Any] | None = None,
                **sections: Mapping[str, Any]) -> Path:
        """A copy of the machine's profile pointed at ``url`` (the machine or a proxy),
        ``driver`` keys in its Modbus section, ``safety={...}`` and the like merged."""

    #: the first holding register of each written channel's float32
    ADDRESSES: ClassVar[dict[str, int]]

    @abstractmethod
    def _words(self, value: float) -> list[int]:
        """A float32 as the machine's map orders its two words."""

    @abstractmethod
    def _value(self, words: list[int]) -> float: ...

    def writes(self, pdu: bytes) -> dict[str, float]:
        """The written channels' values a request writes, decoded as the machine's map
        says (empty: not a write of one)."""
        write = register_write(pdu)
        if write is None:
            return {}
        address, words = write
        out: dict[str, float] = {}
        for name, at in self.ADDRESSES.items():
            i = at - address
            if i >= 0 and i + 1 < len(words):
                out[name] = self._value(words[i:i + 2])
        return out

    def replace(self, pdu: bytes, channel: str, value: float) -> bytes:
        """The same write request with ``value`` for ``channel``."""
        write = register_write(pdu)
        assert write is not None and channel in self.writes(pdu)
        i = self.ADDRESSES[channel] - write[0]
        words = list(write[1])
        words[i:i + 2] = self._words(value)
        return pdu[:6] + struct.pack(f">{len(words)}H", *words)

    def is_restore(self, pdu: bytes) -> bool:
        """A request writing the first put-back channel's value from before the run: the
        restore's first write (no trial writes exactly that float32)."""
        first = self.written[0]
        value = self.writes(pdu).get(first)
        return value is not None and close(value, self.before[first])


class ServedMotor(Machine):
    kind = "served"
    before: ClassVar[dict[str, float]] = {"stroke": 0.7, "start": 0.0}
    #: profiles/maps/linear-motor.modbus.yaml: float32, big-endian words
    ADDRESSES: ClassVar[dict[str, int]] = {"stroke": 0, "start": 2}

    def _serve(self) -> AbstractContextManager[Any]:
        return serving("linear-motor", "--modbus", self.url, "--time-scale", str(TIME_SCALE),
                       log=self.tmp_path / f"serve-{self.starts}.log")

    def _kill(self) -> None:
        if self.server.poll() is None:
            self.server.kill()
            self.server.wait(10)

    def _set_operator_values(self) -> None:
        set_stroke(self.url, self.before["stroke"])

    def held(self) -> dict[str, float]:
        return held(self.url)

    def profile(self, url: str, *, driver: Mapping[str, Any] | None = None,
                **sections: Mapping[str, Any]) -> Path:
        path = profile_copy("linear-motor-modbus", self.tmp_path, url=url,
                            time_scale=TIME_SCALE, **dict(driver or {}))
        return edit(path, **{k: dict(v) for k, v in sections.items()})

    def _words(self, value: float) -> list[int]:
        return list(struct.unpack(">HH", struct.pack(">f", value)))

    def _value(self, words: list[int]) -> float:
        return float(struct.unpack(">f", struct.pack(">HH", *words))[0])


class TankDrive(Machine):
    kind = "thirdparty"
    before: ClassVar[dict[str, float]] = {c: TANK_OPERATOR[c] for c in ("kp", "ki", "kd", "sp")}
    #: float32 in CDAB order (tests/data/thirdparty/tank.modbus.yaml)
    ADDRESSES: ClassVar[dict[str, int]] = dict(FLOATS)

    def __init__(self, tmp_path: Path) -> None:
        super().__init__(tmp_path)
        self.state = tmp_path / "drive.json"

    @property
    def drive(self) -> Drive:
        assert isinstance(self.server, Drive)
        return self.server

    def _serve(self) -> AbstractContextManager[Any]:
        return running(self.port, state=self.state, time_scale=TIME_SCALE)

    def _kill(self) -> None:
        """A drive in a thread ends by closing its server: its connections go with it."""

    def _set_operator_values(self) -> None:
        """A fresh drive holds the operator's values (tests/thirdparty_drive.py)."""

    def held(self) -> dict[str, float]:
        now = self.drive.holding()
        return {c: now[c] for c in self.before}

    def profile(self, url: str, *, driver: Mapping[str, Any] | None = None,
                **sections: Mapping[str, Any]) -> Path:
        port = int(url.rsplit(":", 1)[1])
        return tank_profile(self.tmp_path, port, driver=driver, **sections)

    def _words(self, value: float) -> list[int]:
        return float_words(value)

    def _value(self, words: list[int]) -> float:
        return words_float(words)


@contextmanager
def machine(kind: str, tmp_path: Path) -> Iterator[Machine]:
    """The machine of ``kind`` (see :data:`KINDS`), serving until the block ends."""
    m: Machine = ServedMotor(tmp_path) if kind == "served" else TankDrive(tmp_path)
    m.start()
    try:
        yield m
    finally:
        m.stop()
