"""A contract checker for drivers, as gymnasium's ``check_env`` and the plant checker
(:mod:`carlatune.drivers.sim.check`).

``check_driver(driver)`` takes a driver that is not open yet, opens it, and returns the
breaches of the driver contract (``drivers/base.py``, docs/architecture.md) it found, one
line each, naming the driver and what failed (an empty list: none):

- ``inputs`` and ``outputs`` are Channels named by their keys, with ordered limits; there
  is at least one of each; ``reads_back`` says yes or no for every input and ``lock_key``
  is None or a string, both before opening; the clock has ``now()`` (a finite number, never
  going back) and ``sleep()``;
- ``open`` and ``close`` are idempotent (the backend's ``_open`` and ``_close`` run once
  each), the driver is a context manager that is open inside its block, and I/O outside it
  is a :class:`DriverError`;
- ``write`` refuses an unknown name, a non-finite value and a value outside the channel's
  limits with a :class:`UsageError` *before anything is sent* (the backend's ``_write`` is
  counted: a refused write that reaches it sent part of the set), and sends a good set in
  one call;
- ``read`` returns a finite float for exactly the names asked (all outputs when none are
  named) and refuses an unknown name;
- ``read_back`` agrees with ``reads_back``: values for exactly the inputs that read back,
  None for one that does not, and a value written is the value read back.

It writes to the machine: each input gets the value it holds (where it reads back), else 0
or the limit nearest to it. Run it against a simulated or served machine (``carlatune
serve``), never a real one. The driver is closed when it returns.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

from carlatune.drivers.base import Channel, Driver

from carlatune.errors import CarlatuneError, DriverError, UsageError

#: how close a value read back must be to the one written (a float32 register holds about
#: 7 significant digits; carlatune.restore checks its put-back alike)
REL_TOL, ABS_TOL = 1e-6, 1e-9
#: an input name no driver has
UNKNOWN = "no-such-channel-of-any-machine"

_HOOKS = ("_open", "_close", "_write")


class _Problems:
    def __init__(self, driver: Driver) -> None:
        self.name = driver.kind or type(driver).__name__
        self.found: list[str] = []

    def add(self, what: str) -> None:
        self.found.append(f"driver {self.name!r}: {what}")

    def check(self, what: str, call: Callable[[], Any]) -> Any:
        """``call()``; a problem (and None) if it raises."""
        try:
            return call()
        except Exception as err:
            self.add(f"{what} raised {type(err).__name__}: {err}")
            return None

    def expect(self, what: str, refusal: type[Exception], call: Callable[[], Any]) -> None:
        """``call()`` must raise ``refusal``; a problem if it raises anything else or
        nothing."""
        try:
            call()
        except refusal:
            pass
        except Exception as err:
            self.add(f"{what} raised {type(err).__name__} ({err}), not {refusal.__name__}")
        else:
            self.add(f"{what} was not refused")


@contextmanager
def _counting(driver: Driver) -> Iterator[dict[str, list[Any]]]:
    """The backend's calls of ``_open``, ``_close`` and ``_write`` (their arguments), while
    the block runs: each hook is wrapped on the instance and unwrapped after."""
    calls: dict[str, list[Any]] = {hook: [] for hook in _HOOKS}
    for hook in _HOOKS:
        real = getattr(driver, hook)

        def counted(*args: Any, _real: Callable[..., Any] = real,
                    _calls: list[Any] = calls[hook]) -> Any:
            _calls.append(args)
            return _real(*args)
        setattr(driver, hook, counted)
    try:
        yield calls
    finally:
        for hook in _HOOKS:
            delattr(driver, hook)


def _channels(p: _Problems, kind: str, channels: Any) -> None:
    if not isinstance(channels, Mapping) or not channels:
        p.add(f"has no {kind} (a mapping of name -> Channel)")
        return
    for key, ch in channels.items():
        if not isinstance(ch, Channel) or ch.name != key:
            p.add(f"{kind} entry {key!r} is not a Channel named {key!r}")
        elif math.isnan(ch.low) or math.isnan(ch.high) or not ch.low <= ch.high:
            p.add(f"{kind} {key!r}: limits [{ch.low}, {ch.high}] are not ordered")


def _clock(p: _Problems, driver: Driver) -> None:
    clock = driver.clock
    if not (callable(getattr(clock, "now", None)) and callable(getattr(clock, "sleep", None))):
        p.add(f"clock {clock!r} has no now() and sleep()")
        return
    first = p.check("clock.now()", clock.now)
    p.check("clock.sleep(0)", lambda: clock.sleep(0.0))
    second = p.check("clock.now()", clock.now)
    for t in (first, second):
        if t is not None and not (isinstance(t, float | int) and math.isfinite(t)):
            p.add(f"clock.now() gave {t!r}, not a finite number of seconds")
            return
    if first is not None and second is not None and second < first:
        p.add(f"clock.now() went back, from {first} to {second}")


def _safe_value(ch: Channel, held: float | None) -> float:
    """What the check writes to an input: what it holds, else 0 or the limit nearest 0."""
    if held is not None:
        return held
    return min(max(0.0, ch.low), ch.high)


def _refused(p: _Problems, driver: Driver, writes: list[Any], what: str,
             values: Mapping[str, float]) -> None:
    """``write(values)`` must raise UsageError with nothing sent."""
    sent = len(writes)
    p.expect(f"write of {what}", UsageError, lambda: driver.write(values))
    if len(writes) > sent:
        p.add(f"write of {what} reached the backend ({writes[sent:]}): a refused write "
              "must send nothing")


def _writes(p: _Problems, driver: Driver, writes: list[Any],
            good: dict[str, float]) -> None:
    first = next(iter(driver.inputs))
    other = dict(good)  # a good value beside each bad one: none of the set may go out
    _refused(p, driver, writes, f"an unknown input {UNKNOWN!r}", {**other, UNKNOWN: 0.0})
    for bad in (math.nan, math.inf):
        _refused(p, driver, writes, f"{first} = {bad}", {**other, first: bad})
    for name, c in driver.inputs.items():
        if math.isfinite(c.high):
            above = c.high + max(1.0, abs(c.high))
            _refused(p, driver, writes, f"{name} = {above:g} above its limit {c.high:g}",
                     {**other, name: above})
            break
    for name, c in driver.inputs.items():
        if math.isfinite(c.low):
            below = c.low - max(1.0, abs(c.low))
            _refused(p, driver, writes, f"{name} = {below:g} below its limit {c.low:g}",
                     {**other, name: below})
            break
    sent = len(writes)
    if p.check(f"write of {good}", lambda: driver.write(good)) is None and \
            len(writes) != sent + 1:
        p.add(f"a good write reached the backend {len(writes) - sent} times, not once "
              f"(_write must send the whole set)")


def _reads(p: _Problems, driver: Driver) -> None:
    outputs = list(driver.outputs)
    for names in (None, outputs, outputs[:1]):
        got = p.check(f"read({names})", functools.partial(driver.read, names))
        if got is None:
            continue
        asked = outputs if names is None else names
        if not isinstance(got, dict) or set(got) != set(asked):
            p.add(f"read({names}) gave {sorted(got) if isinstance(got, dict) else got!r}, "
                  f"not {sorted(asked)}")
            continue
        for name, value in got.items():
            if not (type(value) is float and math.isfinite(value)):
                p.add(f"read({names}): {name} = {value!r} is not a finite float")
    p.expect("read of an unknown output", UsageError, lambda: driver.read([UNKNOWN]))


def _read_backs(p: _Problems, driver: Driver, says: Mapping[str, bool]
                ) -> dict[str, float]:
    """What the inputs that read back hold (checking read_back against reads_back)."""
    held: dict[str, float] = {}
    for name, readable in says.items():
        got = p.check(f"read_back([{name!r}])", functools.partial(driver.read_back, [name]))
        if readable and not (isinstance(got, dict) and set(got) == {name}):
            p.add(f"reads_back({name!r}) is True, but read_back([{name!r}]) gave {got!r}")
        elif not readable and got is not None:
            p.add(f"reads_back({name!r}) is False, but read_back([{name!r}]) gave {got!r} "
                  "(None: the medium cannot tell)")
        elif readable:
            value = got[name]
            if not (type(value) is float and math.isfinite(value)):
                p.add(f"read_back: {name} = {value!r} is not a finite float")
            else:
                held[name] = value
    every = [n for n, r in says.items() if r]
    if every:
        got = p.check(f"read_back({every})", functools.partial(driver.read_back, every))
        if got is not None and set(got) != set(every):
            p.add(f"read_back({every}) gave {sorted(got)}")
    return held


def _written_reads_back(p: _Problems, driver: Driver, good: Mapping[str, float],
                        held: Mapping[str, float]) -> None:
    if not held:
        return
    got = p.check("read_back after a write", lambda: driver.read_back(list(held)))
    for name, value in (got or {}).items():
        if not math.isclose(value, good[name], rel_tol=REL_TOL, abs_tol=ABS_TOL):
            p.add(f"wrote {name} = {good[name]!r}, read back {value!r}")


def check_driver(driver: Driver) -> list[str]:
    """The breaches of the driver contract by ``driver`` (not open yet; closed on return),
    one line each; empty when it keeps the contract. Writes to the machine: see the module's
    docstring."""
    p = _Problems(driver)
    if driver.is_open:
        return [f"driver {p.name!r}: is open before open() was called"]
    _channels(p, "inputs", driver.inputs)
    _channels(p, "outputs", driver.outputs)
    if p.found:  # nothing more can be asked of a driver without channels
        return p.found
    key = p.check("lock_key()", driver.lock_key)
    if key is not None and not isinstance(key, str):
        p.add(f"lock_key() gave {key!r}, not None or a string")
    says: dict[str, bool] = {}
    for name in driver.inputs:
        r = p.check(f"reads_back({name!r})", functools.partial(driver.reads_back, name))
        if not isinstance(r, bool):
            p.add(f"reads_back({name!r}) gave {r!r}, not True or False")
        says[name] = r is True
    _clock(p, driver)
    p.expect("write before open", DriverError, lambda: driver.write({}))
    p.expect("read before open", DriverError, lambda: driver.read(None))
    good: dict[str, float] = {}
    with _counting(driver) as calls:
        try:
            with driver as entered:
                if entered is not driver:
                    p.add(f"'with driver as d' gave {entered!r}, not the driver")
                if not driver.is_open:
                    p.add("not open inside its 'with' block")
                p.check("a second open()", driver.open)
                if len(calls["_open"]) != 1:
                    p.add(f"open() twice ran _open {len(calls['_open'])} times, not once")
                held = _read_backs(p, driver, says)
                good.update({n: _safe_value(c, held.get(n)) for n, c in driver.inputs.items()})
                _writes(p, driver, calls["_write"], good)
                _written_reads_back(p, driver, good, held)
                _reads(p, driver)
        except CarlatuneError as err:
            p.add(f"open, or I/O on an open driver, raised {type(err).__name__}: {err}")
            return p.found
        if driver.is_open:
            p.add("still open after its 'with' block")
        p.check("a second close()", driver.close)
        if len(calls["_close"]) != 1:
            p.add(f"close() twice ran _close {len(calls['_close'])} times, not once")
    p.expect("write after close", DriverError, lambda: driver.write(good))
    return p.found
