"""Which CAN bus: interface, channel, bitrate and extra options, and how to open it.

On the command line a bus is written ``interface:channel[,key=value...]``, e.g.
``udp_multicast:239.74.163.2,port=43113`` or ``virtual:test``. python-can reads the user's
``can.conf`` and ``CAN_*`` environment variables unless told not to; carlatune tells it not
to (``ignore_config=True``) unless a profile sets ``use_can_conf: true``, so that a run does
the same thing on every computer.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import can

from carlatune.errors import DriverError, UsageError
from carlatune.names import suggest


def interfaces() -> list[str]:
    return sorted(can.interfaces.VALID_INTERFACES)


@dataclass(frozen=True)
class BusConfig:
    interface: str | None
    channel: str | None
    bitrate: int | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    use_can_conf: bool = False

    def __str__(self) -> str:
        opts = "".join(f",{k}={v}" for k, v in self.options.items())
        return f"{self.interface or '(can.conf)'}:{self.channel or '(can.conf)'}{opts}"

    def open(self) -> can.BusABC:
        kwargs: dict[str, Any] = dict(self.options)
        if self.bitrate is not None:
            kwargs["bitrate"] = self.bitrate
        if self.interface is not None:
            kwargs["interface"] = self.interface
        if self.channel is not None:
            kwargs["channel"] = self.channel
        try:
            return can.Bus(ignore_config=not self.use_can_conf, **kwargs)
        except (can.CanError, ImportError, OSError, ValueError, TypeError) as err:
            raise DriverError(f"cannot open CAN bus {self}: {err}") from err


def _value(text: str) -> Any:
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_bus(text: str, what: str = "--can") -> BusConfig:
    """``interface:channel[,key=value...]`` (the channel may itself hold colons: IPv6)."""
    interface, sep, rest = text.partition(":")
    if not sep or not interface or not rest:
        raise UsageError(f"{what}: expected interface:channel[,key=value], got {text!r}")
    if interface not in can.interfaces.VALID_INTERFACES:
        raise UsageError(f"{what}: unknown CAN interface {interface!r}"
                         f"{suggest(interface, interfaces())}; known: {', '.join(interfaces())}")
    channel, *pairs = rest.split(",")
    options: dict[str, Any] = {}
    bitrate: int | None = None
    for pair in pairs:
        key, eq, value = pair.partition("=")
        if not eq or not key:
            raise UsageError(f"{what}: expected key=value after the channel, got {pair!r}")
        if key == "bitrate":
            if not value.isdigit():
                raise UsageError(f"{what}: bitrate must be an integer, got {value!r}")
            bitrate = int(value)
        else:
            options[key] = _value(value)
    return BusConfig(interface, channel, bitrate, options)
