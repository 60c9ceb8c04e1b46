"""Reception: a python-can Listener keeping each signal's latest value and its arrival time.

Frames the layout does not list are ignored (a bus carries other traffic, and on
``udp_multicast`` a sender sees its own frames). A listed frame that does not decode is
remembered against its frame, so that reading one of its signals names the frame and the
reason. A bus error stops the notifier (python-can would otherwise keep calling ``recv``
on a broken bus) and is raised on the next read.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

import can
import cantools
from carlatune.drivers.can.dbc import CanLayout


@dataclass
class Sample:
    value: float
    at: float


class Receiver(can.Listener):
    def __init__(self, layout: CanLayout, monotonic: Callable[[], float]) -> None:
        self.layout = layout
        self.monotonic = monotonic
        self.latest: dict[str, Sample] = {}
        self.bad: dict[int, tuple[float, str]] = {}  # frame id -> (when, why)
        self.error: Exception | None = None
        self.notifier: can.Notifier | None = None
        self.changed = threading.Condition()

    def on_message_received(self, msg: can.Message) -> None:
        frame = self.layout.received.get(msg.arbitration_id)
        if frame is None or msg.is_error_frame or msg.is_remote_frame:
            return
        now = self.monotonic()
        try:
            decoded = frame.decode(bytes(msg.data), decode_choices=False, scaling=True)
        except (cantools.database.DecodeError, ValueError, KeyError) as err:
            with self.changed:
                self.bad[frame.frame_id] = (now, str(err) or type(err).__name__)
                self.changed.notify_all()
            return
        with self.changed:
            for name, value in decoded.items():
                if isinstance(value, int | float):
                    self.latest[name] = Sample(float(value), now)
            self.bad.pop(frame.frame_id, None)
            self.changed.notify_all()

    def on_error(self, exc: Exception) -> None:
        with self.changed:
            self.error = exc
            self.changed.notify_all()
        if self.notifier is not None:
            # called from the notifier's own thread: stop it without joining itself
            self.notifier.stop(timeout=0)
