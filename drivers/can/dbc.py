"""A machine's CAN database (DBC, or any format cantools reads), checked for the driver.

Channels are signal names, so a name must be unique across frames; command frames are the
ones the tuner sends, every other frame is received.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cantools
from cantools.database.can import Database, Message, Signal
from carlatune.drivers.base import Channel
from carlatune.drivers.section import Place, place_of

from carlatune.names import suggest


def load_database(path: Path, key: str | Place) -> Database:
    """The database at ``path``; ``key`` is where the profile or map names it."""
    where = place_of(key)
    try:
        db = cantools.database.load_file(str(path), strict=True)
    except (OSError, cantools.database.UnsupportedDatabaseFormatError,
            cantools.database.Error, ValueError) as err:
        raise where.error(f"{path}: not a CAN database cantools can read: {err}") from None
    if not isinstance(db, Database):
        raise where.error(f"{path}: a diagnostics database, not a CAN one")
    return db


def frame_label(frame: Message) -> str:
    return f"frame {frame.name!r} (0x{frame.frame_id:X})"


def signal_channel(signal: Signal) -> Channel:
    low = -math.inf if signal.minimum is None else float(signal.minimum)
    high = math.inf if signal.maximum is None else float(signal.maximum)
    return Channel(signal.name, unit=signal.unit or "", low=low, high=high,
                   description=str(signal.comment or ""))


@dataclass(frozen=True)
class CanLayout:
    """Which frame carries each signal, split into commands (sent) and the rest."""

    db: Database
    commands: dict[str, Message]  # frame name -> frame
    received: dict[int, Message]  # frame id -> frame
    frame_of: dict[str, Message]  # signal -> frame

    @classmethod
    def build(cls, db: Database, command_frames: list[str], key: str | Place) -> CanLayout:
        where = place_of(key)
        names = [m.name for m in db.messages]
        commands: dict[str, Message] = {}
        for name in command_frames:
            if name not in names:
                raise where.child(name).error(f"the database has no frame {name!r}"
                                              f"{suggest(name, names)}")
            commands[name] = db.get_message_by_name(name)
        frame_of: dict[str, Message] = {}
        for frame in db.messages:
            for signal in frame.signals:
                other = frame_of.get(signal.name)
                if other is not None:
                    raise where.error(f"signal {signal.name!r} is in both {frame_label(other)}"
                                      f" and {frame_label(frame)}: channel names must be "
                                      f"unique")
                frame_of[signal.name] = frame
        received = {m.frame_id: m for m in db.messages if m.name not in commands}
        return cls(db, commands, received, frame_of)

    def inputs(self) -> dict[str, Channel]:
        return {s.name: signal_channel(s) for f in self.commands.values() for s in f.signals}

    def outputs(self) -> dict[str, Channel]:
        return {s.name: signal_channel(s) for f in self.received.values() for s in f.signals}

    def require_signal(self, name: str, key: str | Place) -> Message:
        frame = self.frame_of.get(name)
        if frame is None:
            raise place_of(key).error(f"the database has no signal {name!r}"
                                      f"{suggest(name, self.frame_of)}")
        return frame


def initial_value(signal: Signal) -> float:
    """A command signal's value before anything is written: its DBC initial value, else 0
    brought inside its range."""
    if isinstance(signal.initial, int | float):
        return float(signal.initial)
    low = -math.inf if signal.minimum is None else float(signal.minimum)
    high = math.inf if signal.maximum is None else float(signal.maximum)
    return max(min(0.0, high), low)
