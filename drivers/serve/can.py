"""A simulated plant served on a CAN bus (python-can), in wall-clock time.

The plant receives the command frames of its DBC (the latest value of each signal is
latched, clamped into the signal's range) and sends every status frame after each batch of
steps, so the status frames come at the plant's step rate. Frames it does not know, and its
own frames echoed back by ``udp_multicast``, are ignored.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

import can
import cantools
from carlatune.drivers.can.bus import BusConfig
from carlatune.drivers.can.dbc import CanLayout, frame_label
from carlatune.drivers.serve.stepper import Stepper
from carlatune.drivers.sim.plant import Plant

from carlatune.errors import DriverError, UsageError

log = logging.getLogger("carlatune.serve")


def check_coverage(plant: Plant, layout: CanLayout) -> None:
    """Every plant input in a command frame, every output in a received frame; an output
    named as an input reads that input back, which a CAN command cannot: it needs none."""
    inputs, outputs = layout.inputs(), layout.outputs()
    for name in plant.inputs:
        if name not in inputs:
            raise UsageError(f"DBC: plant input {name!r} is in no command frame")
    for name in plant.outputs:
        if name not in outputs and name not in plant.inputs:
            raise UsageError(f"DBC: plant output {name!r} is in no received frame")


class CommandListener(can.Listener):
    def __init__(self, server: CanPlantServer) -> None:
        self.server = server
        self.frames = {f.frame_id: f for f in server.layout.commands.values()}
        self.error: Exception | None = None

    def on_message_received(self, msg: can.Message) -> None:
        frame = self.frames.get(msg.arbitration_id)
        if frame is None:
            return
        try:
            decoded = frame.decode(bytes(msg.data), decode_choices=False)
        except (cantools.database.DecodeError, ValueError) as err:
            log.info("%s does not decode: %s", frame_label(frame), err)
            return
        self.server.latch({k: float(v) for k, v in decoded.items()
                           if isinstance(v, int | float)})

    def on_error(self, exc: Exception) -> None:
        self.error = exc
        self.server.stop.set()


class CanPlantServer:
    def __init__(self, plant: Plant, layout: CanLayout, bus: BusConfig, *,
                 time_scale: float = 1.0, seed: int | None = None) -> None:
        check_coverage(plant, layout)
        self.plant = plant
        self.layout = layout
        self.bus_config = bus
        self.time_scale = time_scale
        self.latched = plant.defaults()
        self.outputs = plant.reset(seed=seed)
        self.steps = 0
        self.stop = threading.Event()
        self._lock = threading.Lock()
        self._status = list(layout.received.values())
        #: inputs received since the plant last stepped, and the input states it must
        #: still step on (values replaced before it saw them)
        self._unseen: set[str] = set()
        self._pending: list[dict[str, float]] = []

    def latch(self, values: dict[str, float]) -> None:
        with self._lock:
            new = dict(self.latched)
            for name, value in values.items():
                ch = self.plant.inputs.get(name)
                if ch is not None and math.isfinite(value):
                    new[name] = min(max(value, ch.low), ch.high)
            if any(n in self._unseen and new[n] != self.latched[n] for n in values
                   if n in new):
                # a start pulse shorter than the stepping's latency must not vanish
                self._pending.append(dict(self.latched))
            self._unseen.update(n for n in values if n in self.plant.inputs)
            self.latched = new

    def take_inputs(self) -> tuple[list[dict[str, float]], dict[str, float]]:
        """The input states still to step on once each, and the latest inputs."""
        with self._lock:
            pending, self._pending = self._pending, []
            self._unseen.clear()
            return pending, dict(self.latched)

    def _send_status(self, bus: can.BusABC) -> None:
        for frame in self._status:
            values = {}
            for sig in frame.signals:
                v = self.outputs.get(sig.name, 0.0)
                v = v if math.isfinite(v) else 0.0
                low = -math.inf if sig.minimum is None else sig.minimum
                high = math.inf if sig.maximum is None else sig.maximum
                values[sig.name] = min(max(v, low), high)
            data = frame.encode(values, strict=False)
            bus.send(can.Message(arbitration_id=frame.frame_id, data=data,
                                 is_extended_id=frame.is_extended_frame, is_fd=frame.is_fd))

    def serve(self, on_ready: Callable[[], None] | None = None,
              monotonic: Callable[[], float] = time.monotonic) -> None:
        """Serve until :attr:`stop` is set (from a signal handler or another thread)."""
        bus = self.bus_config.open()
        listener = CommandListener(self)
        notifier = can.Notifier(bus, [listener], timeout=0.1)
        try:
            stepper = Stepper(self.plant.dt, self.time_scale, monotonic())
            if on_ready is not None:
                on_ready()
            while not self.stop.is_set():
                n = stepper.due(monotonic())
                if n:
                    pending, inputs = self.take_inputs()
                    for state in pending:
                        self.outputs = self.plant.step(state)
                    for _ in range(n):
                        self.outputs = self.plant.step(inputs)
                    self.steps += n + len(pending)
                    try:
                        self._send_status(bus)
                    except can.CanError as err:
                        raise DriverError(f"serving on {self.bus_config}: {err}") from err
                self.stop.wait(max(stepper.next_time() - monotonic(), 0.0))
            if listener.error is not None:
                raise DriverError(f"serving on {self.bus_config}: bus error: {listener.error}")
        finally:
            notifier.stop(timeout=1.0)
            bus.shutdown()
