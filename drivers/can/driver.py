"""``CanDriver``: named signals on a CAN bus, described by a DBC file.

Writes encode the command frame that carries the signal (its other signals keep their last
written or initial values) and send it at once; a frame with a period is then repeated at
that period by python-can's broadcast manager, as machines with a command watchdog expect.
Periodic sending starts at a frame's first write, never at open, so nothing is commanded
before the loop decides what to command. Reads return each signal's latest received value,
refusing one older than its staleness limit.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import can
import cantools
from cantools.database.can import Message
from carlatune.drivers.base import Clock, Driver, ScaledClock
from carlatune.drivers.can.bus import BusConfig, interfaces
from carlatune.drivers.can.dbc import CanLayout, frame_label, initial_value, load_database
from carlatune.drivers.can.receiver import Receiver
from carlatune.drivers.section import Place, Section

from carlatune.errors import DriverError, DriverTimeout, LinkError
from carlatune.yamlload import read_yaml

log = logging.getLogger("carlatune.drivers.can")

BUS_KEYS = ("interface", "channel", "bitrate", "bus_options", "use_can_conf")
LAYOUT_KEYS = ("dbc", "commands", "stale_after", "signals")
SECTION_KEYS = (*BUS_KEYS, *LAYOUT_KEYS, "timeout", "time_scale", "map")
MAP_KEYS = (*BUS_KEYS, *LAYOUT_KEYS, "machine")


class CanDriver(Driver):
    kind = "can"

    def __init__(self, bus: BusConfig, layout: CanLayout, *,
                 periods: Mapping[str, float | None] | None = None,
                 stale_after: Mapping[str, float] | None = None, default_stale: float = 0.5,
                 timeout: float = 1.0, clock: Clock | None = None,
                 monotonic: Callable[[], float] = time.monotonic) -> None:
        self.bus_config = bus
        self.layout = layout
        self.periods = dict(periods or {})
        self.stale_after = {name: dict(stale_after or {}).get(name, default_stale)
                            for name in layout.outputs()}
        self.timeout = timeout
        self._monotonic = monotonic
        super().__init__(layout.inputs(), layout.outputs(), clock=clock)
        self._bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._receiver: Receiver | None = None
        self._tasks: dict[str, can.broadcastmanager.CyclicSendTaskABC] = {}
        self._commanded: dict[str, dict[str, float]] = {}
        self._opened_at = 0.0

    # -- configuration --------------------------------------------------------------------
    @classmethod
    def from_config(cls, config: Mapping[str, Any], *, base_dir: Path,
                    seed: int | None = None) -> CanDriver:
        """``driver: {can: {...}}``; keys documented in docs/drivers.md."""
        s = Section(config, "driver.can", SECTION_KEYS)
        merged: dict[str, Any] = {}
        # a key the map file gives and the profile does not: its errors name the map's line
        origins: dict[str, Place] = {}
        dbc_dir = base_dir
        if s.has("map"):
            map_path = s.file("map", base_dir)
            dbc_dir = map_path.parent
            doc = read_yaml(map_path, "CAN map")
            top = Place.top(doc)
            merged.update(Section(doc.data, top, MAP_KEYS).data)
            merged.pop("machine", None)
            origins = {k: top.child(k) for k in merged if k not in config}
        if s.has("dbc"):
            dbc_dir = base_dir
        merged.update({k: v for k, v in config.items() if k != "map"})
        m = Section(merged, "driver.can", SECTION_KEYS, origins=origins)
        use_conf = m.flag("use_can_conf", False)
        if not use_conf and not (m.has("interface") and m.has("channel")):
            missing = "interface" if not m.has("interface") else "channel"
            raise m.error(missing, "required unless use_can_conf is true")
        interface = m.choice("interface", interfaces()) if m.has("interface") else None
        channel = str(m.raw("channel")) if m.has("channel") else None
        bitrate = m.integer("bitrate", low=1, high=10_000_000) if m.has("bitrate") else None
        bus = BusConfig(interface, channel, bitrate, dict(m.mapping("bus_options")), use_conf)
        if not m.has("dbc"):
            raise m.error("dbc", "a DBC file is required")
        db = load_database(m.file("dbc", dbc_dir), m.place("dbc"))
        commands = m.mapping("commands")
        layout = CanLayout.build(db, [str(k) for k in commands], m.place("commands"))
        periods: dict[str, float | None] = {}
        for name, spec in commands.items():
            c = Section(spec if spec is not None else {}, m.place("commands").child(name),
                        ("period",))
            periods[str(name)] = (c.number("period", positive=True, high=3600.0)
                                  if c.has("period") else None)
        stale: dict[str, float] = {}
        sig = m.mapping("signals")
        for name, spec in sig.items():
            path = m.place("signals").child(name)
            frame = layout.require_signal(str(name), path)
            if frame.name in layout.commands:
                raise path.error(f"signal {name!r} is a command ({frame_label(frame)}), not "
                                 "a received signal")
            c = Section(spec, path, ("stale_after",))
            stale[str(name)] = c.number("stale_after", positive=True)
        time_scale = m.number("time_scale", 1.0, positive=True)
        return cls(bus, layout, periods=periods, stale_after=stale,
                   default_stale=m.number("stale_after", 0.5, positive=True),
                   timeout=m.number("timeout", 1.0, positive=True, high=60.0),
                   clock=ScaledClock(time_scale) if time_scale != 1.0 else None)

    def address(self) -> str:
        bitrate = f" at {self.bus_config.bitrate} bit/s" if self.bus_config.bitrate else ""
        scale = self.clock.scale if isinstance(self.clock, ScaledClock) else 1.0
        return f"{self.bus_config}{bitrate}" + (f", time scale {scale:g}" if scale != 1.0
                                                  else "")

    def lock_key(self) -> str:
        # the bus, not the bitrate: every node on one bus runs at its rate; the options
        # are part of it (a udp_multicast bus is its group and its port)
        b = self.bus_config
        opts = "".join(f",{k}={b.options[k]}" for k in sorted(b.options))
        conf = " (can.conf)" if b.use_can_conf else ""
        return f"can {b.interface or ''}:{b.channel or ''}{opts}{conf}"

    # -- lifecycle --------------------------------------------------------------------------
    def _open(self) -> None:
        self._bus = self.bus_config.open()
        self._receiver = Receiver(self.layout, self._monotonic)
        self._notifier = can.Notifier(self._bus, [self._receiver], timeout=0.1)
        self._receiver.notifier = self._notifier
        self._commanded = {name: {s.name: initial_value(s) for s in frame.signals}
                           for name, frame in self.layout.commands.items()}
        self._opened_at = self._monotonic()

    def _close(self) -> None:
        for task in self._tasks.values():
            task.stop()
        self._tasks.clear()
        if self._notifier is not None:
            self._notifier.stop(timeout=1.0)
            self._notifier = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    # -- I/O --------------------------------------------------------------------------------
    def _write(self, values: Mapping[str, float]) -> None:
        bus = self._bus
        assert bus is not None
        by_frame: dict[str, dict[str, float]] = {}
        for name, value in values.items():
            by_frame.setdefault(self.layout.frame_of[name].name, {})[name] = value
        # one frame per command message, carrying all of its updated signals; every frame
        # encoded before the first is sent, so a value that does not encode sends nothing
        frames: list[tuple[str, Message, dict[str, float], can.Message]] = []
        for frame_name, updates in by_frame.items():
            frame = self.layout.commands[frame_name]
            signals = {**self._commanded[frame_name], **updates}
            data = self._encode(frame, signals)
            frames.append((frame_name, frame, signals, can.Message(
                arbitration_id=frame.frame_id, data=data,
                is_extended_id=frame.is_extended_frame, is_fd=frame.is_fd)))
        for frame_name, frame, signals, msg in frames:
            try:
                bus.send(msg, timeout=self.timeout)
                period = self.periods.get(frame_name)
                task = self._tasks.get(frame_name)
                if period is not None and task is None:
                    self._tasks[frame_name] = bus.send_periodic(msg, period)
                elif task is not None and isinstance(task,
                                                     can.broadcastmanager.ModifiableCyclicTaskABC):
                    task.modify_data(msg)
            except can.CanError as err:
                raise LinkError(f"sending {frame_label(frame)}: CAN bus error: {err}") from err
            self._commanded[frame_name] = signals

    def _encode(self, frame: Message, signals: Mapping[str, float]) -> bytes:
        try:
            return bytes(frame.encode(dict(signals), scaling=True, strict=True))
        except (cantools.database.EncodeError, ValueError, KeyError) as err:
            raise DriverError(f"encoding {frame_label(frame)}: {err}") from err

    def _read(self, names: Sequence[str]) -> Mapping[str, float]:
        rx = self._receiver
        assert rx is not None
        out: dict[str, float] = {}
        with rx.changed:
            for name in names:
                out[name] = self._latest(rx, name)
        return out

    def _latest(self, rx: Receiver, name: str) -> float:
        """The signal's latest value; waits for its first frame up to ``timeout``."""
        frame = self.layout.frame_of[name]
        what = f"signal {name!r} in {frame_label(frame)}"
        deadline = self._opened_at + self.timeout
        while True:
            if rx.error is not None:
                raise LinkError(f"{what}: CAN bus error on {self.bus_config}: {rx.error}")
            bad = rx.bad.get(frame.frame_id)
            sample = rx.latest.get(name)
            if bad is not None and (sample is None or bad[0] >= sample.at):
                raise DriverError(f"{what}: the last frame does not decode: {bad[1]}")
            now = self._monotonic()
            if sample is not None:
                age = now - sample.at
                if age > self.stale_after[name]:
                    raise DriverTimeout(f"{what}: stale, last frame {age:.3g} s ago (limit "
                                        f"{self.stale_after[name]:g} s)")
                return sample.value
            if now >= deadline:
                raise DriverTimeout(f"{what}: no frame within {self.timeout:g} s of opening "
                                    f"the bus {self.bus_config}")
            # real seconds, in short slices, so an injected clock can never wait forever
            rx.changed.wait(min(deadline - now, 0.05))

