"""Where a Modbus device is: ``tcp://host:port`` or ``rtu:/dev/ttyX?baudrate=19200&...``."""

from __future__ import annotations

import ipaddress
import os
import socket
from dataclasses import dataclass
from urllib.parse import parse_qsl, urlsplit

from carlatune.errors import UsageError
from carlatune.names import suggest

SERIAL_OPTIONS = {"baudrate": 19200, "bytesize": 8, "parity": "N", "stopbits": 1}
PARITIES = ("N", "E", "O")


@dataclass(frozen=True)
class ModbusUrl:
    scheme: str  # "tcp" or "rtu"
    host: str = ""
    port: int = 502
    device: str = ""  # serial device path for rtu
    baudrate: int = 19200
    bytesize: int = 8
    parity: str = "N"
    stopbits: int = 1

    def __str__(self) -> str:
        if self.scheme == "tcp":
            host = f"[{self.host}]" if ":" in self.host else self.host
            return f"tcp://{host}:{self.port}"
        return (f"rtu:{self.device}?baudrate={self.baudrate}&bytesize={self.bytesize}"
                f"&parity={self.parity}&stopbits={self.stopbits}")


def bus_key(url: ModbusUrl) -> str:
    """The url as the lock on its machine names it (carlatune/machinelock.py): one text
    for every way of writing one address. A host name is looked up (``localhost`` and
    ``127.0.0.1`` are one machine; a name that does not resolve stays as written, in lower
    case), a serial device is followed to the file it links to
    (``/dev/serial/by-id/...`` is the ``/dev/ttyUSB0`` it names); the serial settings are
    left out: they are how the port is spoken to, not which port it is."""
    if url.scheme == "tcp":
        return f"tcp://{_host_address(url.host, url.port)}:{url.port}"
    return f"rtu:{os.path.realpath(url.device)}"


def _host_address(host: str, port: int) -> str:
    try:
        address = str(ipaddress.ip_address(host))
    except ValueError:
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
        except (OSError, UnicodeError):
            infos = []
        # the first address is the one a client connects to first
        address = str(infos[0][4][0]) if infos else host.lower()
    return f"[{address}]" if ":" in address else address


def parse_url(text: str, what: str = "url") -> ModbusUrl:
    """Parse a Modbus address; ``what`` names the option or key in the error."""
    if not isinstance(text, str) or not text:
        raise UsageError(f"{what}: expected tcp://host:port or rtu:/dev/ttyX, got {text!r}")
    try:
        parts = urlsplit(text)
    except ValueError as err:  # an unclosed IPv6 bracket: tcp://[::1
        raise UsageError(f"{what}: not an address: {text!r}: {err}") from None
    if parts.scheme == "tcp":
        try:
            port = parts.port
        except ValueError as err:
            raise UsageError(f"{what}: bad port in {text!r}: {err}") from None
        if not parts.hostname:
            raise UsageError(f"{what}: no host in {text!r} (expected tcp://host:port)")
        if parts.path not in ("", "/") or parts.query:
            raise UsageError(f"{what}: unexpected path or query in {text!r}")
        return ModbusUrl("tcp", host=parts.hostname, port=502 if port is None else port)
    if parts.scheme == "rtu":
        device = parts.netloc + parts.path if parts.netloc else parts.path
        if not device:
            raise UsageError(f"{what}: no serial device in {text!r} (expected rtu:/dev/ttyX)")
        options: dict[str, object] = dict(SERIAL_OPTIONS)
        for key, value in parse_qsl(parts.query, keep_blank_values=True):
            if key not in SERIAL_OPTIONS:
                raise UsageError(f"{what}: unknown serial option {key!r}"
                                 f"{suggest(key, SERIAL_OPTIONS)}; "
                                 f"known: {', '.join(SERIAL_OPTIONS)}")
            if key == "parity":
                if value.upper() not in PARITIES:
                    raise UsageError(f"{what}: parity must be N, E or O, got {value!r}")
                options[key] = value.upper()
            else:
                try:
                    options[key] = int(value)
                except ValueError:
                    raise UsageError(f"{what}: {key} must be an integer, got {value!r}") from None
        return ModbusUrl("rtu", device=device, baudrate=int(str(options["baudrate"])),
                         bytesize=int(str(options["bytesize"])), parity=str(options["parity"]),
                         stopbits=int(str(options["stopbits"])))
    raise UsageError(f"{what}: unknown scheme in {text!r}: use tcp://host:port or "
                     f"rtu:/dev/ttyX?baudrate=19200")
