"""The driver interface: open/close, write named inputs, read named outputs, a clock.

Modelled on python-can's ``BusABC``: the base class does the checks every medium needs
(known channel names, finite values, idempotent open/close, logging), and each backend
implements four small private methods (``_open``, ``_close``, ``_write``, ``_read``).

Channel names are the machine's own: a simulated plant's inputs and outputs, the entries of
a Modbus register map, the signals of a CAN DBC file. A profile maps its tuned parameters
and recorded signals onto them.
"""

from __future__ import annotations

import logging
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol

from carlatune.errors import DriverError, UsageError
from carlatune.names import suggest  # re-exported: plugins' drivers use it too

log = logging.getLogger("carlatune.drivers")


@dataclass(frozen=True)
class Channel:
    """One named input or output of a machine, in engineering units."""

    name: str
    unit: str = ""
    low: float = -math.inf
    high: float = math.inf
    description: str = ""

    def contains(self, value: float) -> bool:
        return self.low <= value <= self.high


class Clock(Protocol):
    """Time as the loop sees it (as simple-pid's injected ``time_fn``): tests never sleep."""

    def now(self) -> float:
        """Seconds on a monotonic clock."""
        ...

    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` pass (a simulated plant advances; a real machine waits)."""
        ...


class WallClock:
    """The real clock, for real machines and served simulations."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


class ScaledClock:
    """Machine time = ``scale`` x monotonic wall time: a plant served with ``--time-scale 5``
    runs five machine seconds per wall second, and a driver configured with the same
    ``time_scale`` sees the same machine time, so a profile's settle times and trial
    durations keep their meaning."""

    def __init__(self, scale: float = 1.0, *,
                 monotonic: Callable[[], float] = time.monotonic,
                 sleeper: Callable[[float], None] = time.sleep) -> None:
        if not scale > 0:
            raise ValueError(f"time scale must be > 0, got {scale}")
        self.scale = scale
        self._monotonic = monotonic
        self._sleep = sleeper

    def now(self) -> float:
        return self._monotonic() * self.scale

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self._sleep(seconds / self.scale)


def machine_seconds(clock: object, seconds: float) -> str:
    """``seconds`` measured on a driver's ``clock``, for a message: plain on a wall clock (a
    real machine) or a simulated plant's virtual clock, and with the wall time beside it on
    a scaled clock, whose seconds are not the ones the user waited."""
    scale = clock.scale if isinstance(clock, ScaledClock) else 1.0
    if scale == 1.0:
        return f"{seconds:.3g} s"
    return (f"{seconds:.3g} s of machine time (time scale {scale:g}: {seconds / scale:.3g} s "
            f"of wall time)")



class Driver(ABC):
    """Base class of every driver. Use as a context manager; open and close are idempotent."""

    #: registry name (``driver: {sim: ...}`` -> "sim")
    kind: str = ""

    def __init__(self, inputs: Mapping[str, Channel], outputs: Mapping[str, Channel],
                 clock: Clock | None = None) -> None:
        self.inputs: dict[str, Channel] = dict(inputs)
        self.outputs: dict[str, Channel] = dict(outputs)
        self.clock: Clock = clock if clock is not None else WallClock()
        self._is_open = False

    @classmethod
    def from_config(cls, config: Mapping[str, Any], *, base_dir: Path,
                    seed: int | None = None) -> Driver:
        """Build the driver from its profile section (``driver: {<kind>: <config>}``).

        Each backend validates its own section and raises :class:`ProfileError`-style
        :class:`UsageError` naming the key; ``base_dir`` resolves relative file names (a DBC
        file, a register map) against the profile's folder. Nothing is opened here.
        """
        raise UsageError(f"driver {cls.kind!r} cannot be configured from a profile")

    def address(self) -> str:
        """Where the machine is, for the user to check before a run (a url, a bus); "" when
        the backend does not say."""
        return ""

    def lock_key(self) -> str | None:
        """What identifies the machine on this host, for the lock that keeps a second run
        off it (carlatune/machinelock.py): its bus address, the same text for every way of
        writing one address. None: no lock (a simulated plant, which is the run's own, or a
        backend that does not say)."""
        return None

    # -- lifecycle -----------------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return self._is_open

    def open(self) -> None:
        if not self._is_open:
            self._open()
            self._is_open = True
            log.debug("%s driver opened", self.kind)

    def close(self) -> None:
        if self._is_open:
            try:
                self._close()
            finally:
                self._is_open = False
                log.debug("%s driver closed", self.kind)

    def __enter__(self) -> Driver:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- I/O -----------------------------------------------------------------------------
    def write(self, values: Mapping[str, float]) -> None:
        """Write named inputs. Unknown names, non-finite or out-of-range values are refused
        before anything is sent."""
        self._require_open()
        checked: dict[str, float] = {}
        for name, value in values.items():
            channel = self.inputs.get(name)
            if channel is None:
                raise UsageError(f"unknown input {name!r}{suggest(name, self.inputs)}")
            v = float(value)
            if not math.isfinite(v):
                raise UsageError(f"input {name!r}: refusing to write non-finite value {v}")
            if not channel.contains(v):
                raise UsageError(
                    f"input {name!r}: {v:g} is outside [{channel.low:g}, {channel.high:g}]")
            checked[name] = v
        if checked:
            log.debug("write %s", checked)
            self._write(checked)

    def read(self, names: Sequence[str] | None = None) -> dict[str, float]:
        """Read named outputs (all when ``names`` is None). A non-finite reading is an error
        that names the channel."""
        self._require_open()
        wanted = list(self.outputs) if names is None else list(names)
        for name in wanted:
            if name not in self.outputs:
                raise UsageError(f"unknown output {name!r}{suggest(name, self.outputs)}")
        values = self._read(wanted)
        for name in wanted:
            v = values.get(name)
            if v is None or not math.isfinite(v):
                raise DriverError(f"output {name!r}: non-finite or missing reading {v!r}")
        return {name: float(values[name]) for name in wanted}

    def read_back(self, names: Sequence[str]) -> dict[str, float] | None:
        """The values the machine holds for inputs ``names`` (to verify a write), or None
        when the medium cannot tell (a CAN command frame has no read-back)."""
        self._require_open()
        for name in names:
            if name not in self.inputs:
                raise UsageError(f"unknown input {name!r}{suggest(name, self.inputs)}")
        values = self._read_back(list(names))
        return None if values is None else {n: float(values[n]) for n in names}

    def reads_back(self, name: str) -> bool:
        """Whether :meth:`read_back` can tell what the machine holds for input ``name``,
        known before opening (from the register map, the plant). A backend that
        implements ``_read_back`` says so here too; the default is no, and what cannot be
        read is put back at the profile's values and reported as sent, not verified."""
        return False

    def _read_back(self, names: Sequence[str]) -> Mapping[str, float] | None:
        return None

    def _require_open(self) -> None:
        if not self._is_open:
            raise DriverError(f"{self.kind or type(self).__name__} driver is not open")

    # -- backend hooks ---------------------------------------------------------------------
    @abstractmethod
    def _open(self) -> None: ...

    @abstractmethod
    def _close(self) -> None: ...

    @abstractmethod
    def _write(self, values: Mapping[str, float]) -> None: ...

    @abstractmethod
    def _read(self, names: Sequence[str]) -> Mapping[str, float]: ...
