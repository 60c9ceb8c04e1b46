"""The address flags of ``run`` and ``apply``: click glue over :mod:`carlatune.address`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click


def options(f: Callable[..., Any]) -> Callable[..., Any]:
    """The address flags, as ``run`` and ``apply`` take them (docs/drivers.md, On the
    command line)."""
    for option in reversed([
        click.option("--url", default=None, metavar="URL",
                     help="Modbus: where the device is, tcp://host:port or "
                          "rtu:/dev/ttyX?baudrate=19200 (overrides driver.modbus.url)."),
        click.option("--device-id", type=click.IntRange(0, 255), default=None,
                     help="Modbus: the unit id (overrides driver.modbus.device_id)."),
        click.option("--interface", default=None,
                     help="CAN: python-can's interface, e.g. socketcan, pcan, virtual "
                          "(overrides driver.can.interface)."),
        click.option("--channel", default=None,
                     help="CAN: python-can's channel, e.g. can0 (overrides "
                          "driver.can.channel)."),
        click.option("--bitrate", type=click.IntRange(1, 10_000_000), default=None,
                     help="CAN: bit/s (overrides driver.can.bitrate)."),
    ]):
        f = option(f)
    return f


def given(**flags: Any) -> dict[str, Any]:
    """The flags that were given (None: not given), by driver key."""
    return {key: value for key, value in flags.items() if value is not None}
