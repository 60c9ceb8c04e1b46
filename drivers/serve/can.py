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
from collections.abc import Callable, Mapping

import can
import cantools
from carlatune.drivers.can.bus import BusConfig
from carlatune.drivers.can.dbc import CanLayout, frame_label
from carlatune.drivers.serve.stepper import Stepper
from carlatune.drivers.sim.latch import InputLatch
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
        self.server.receive({k: float(v) for k, v in decoded.items()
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
        self.latch = InputLatch(plant.inputs, plant.defaults())
        self.outputs = plant.reset(seed=seed)
        self.steps = 0
        self.stop = threading.Event()
        self._lock = threading.Lock()
        self._status = list(layout.received.values())
        #: the input states the plant must still step on once each (values replaced
        #: before it saw them: drivers/sim/latch.py), for the stepping thread
        self._pending: list[dict[str, float]] = []

    @property
    def latched(self) -> dict[str, float]:
        """The inputs the plant steps on next."""
        with self._lock:
            return dict(self.latch.values)

    def receive(self, values: Mapping[str, float]) -> None:
        """A command frame's values, from the bus's thread."""
        with self._lock:
            before = self.latch.write(values)
            if before is not None:
                self._pending.append(before)

    def step(self, n: int) -> None:
        """Step the plant once on each input state still owed a step, then ``n`` times on
        the latest inputs."""
        with self._lock:
            pending, self._pending = self._pending, []
            inputs = dict(self.latch.values)
            if n:
                self.latch.stepped()
        for state in pending:
            self.outputs = self.plant.step(state)
        for _ in range(n):
            self.outputs = self.plant.step(inputs)
        self.steps += n + len(pending)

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
                    self.step(n)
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
