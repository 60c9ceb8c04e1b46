"""Register maps and DBC files of the served machines, generated from the plants' channels.

The files in ``profiles/maps/`` are what ``carlatune serve`` exposes and what the machines'
profiles read: they are these builders' text, written by ``python tools/generate_profiles.py``
(a development tool, not installed), and a test checks the shipped files against them for
every registered plant. ``serve`` builds the same maps in memory for a registered plant
without shipped files.

Layout: inputs are holding registers and outputs input registers, float32 with big word
and byte order, in channel order from address 0 (two registers each). On CAN, inputs go
two float32 signals per frame into ``Command<k>`` frames (ids 0x100 + k, sent by the
tuner), outputs into ``Status<k>`` frames (ids 0x200 + k, sent by the plant every step).
Every served machine listens at the same default address (one machine served at a time),
written into its map files so that ``serve`` and the profile read it from one place.

One map serves a plant under every option set its built-in profiles give it (``serve
wire-winder-round`` reads ``wire-winder``'s files), so each channel's limits are the widest
of the plant's defaults and of those option sets: round flanges move further than flat ones.

A plant that stands for a user's own drive has hand-written files instead
(:data:`HAND_WRITTEN`): the process plant is served with the register map and DBC of the
``pid-loop`` templates, the layout of a real drive (scaled integer readings, a working
set-point in a status frame) that a generator from channels would not write, so that the
template a user copies is the one ``carlatune serve`` rehearses it against.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import yaml
from cantools.database.can import Database, Message, Node, Signal
from cantools.database.conversion import BaseConversion
from carlatune.drivers.base import Channel
from carlatune.drivers.sim.plant import Plant, make_plant

DEFAULT_MODBUS_URL = "tcp://127.0.0.1:5020"
DEFAULT_DEVICE_ID = 1
DEFAULT_CAN_INTERFACE = "udp_multicast"
DEFAULT_CAN_GROUP = "239.74.163.2"
DEFAULT_CAN_PORT = 43113
DEFAULT_STALE_AFTER = 0.5
COMMAND_BASE_ID = 0x100
STATUS_BASE_ID = 0x200
SIGNALS_PER_FRAME = 2

#: plant -> the stem of its hand-written files in profiles/maps (<stem>.modbus.yaml,
#: <stem>.can.yaml, <stem>.dbc), which the generator leaves alone
HAND_WRITTEN: dict[str, str] = {"process": "pid-loop"}


def served_stem(plant: str) -> str:
    """The stem of the map files ``carlatune serve`` reads for ``plant``."""
    return HAND_WRITTEN.get(plant, plant)


def header(machine: str) -> str:
    return (f"# {machine}: generated from the plant's channels (carlatune.drivers.serve.maps);\n"
            f"# regenerate with `python tools/generate_profiles.py`, do not edit.\n")


def _limits(ch: Channel) -> dict[str, float]:
    out: dict[str, float] = {}
    if math.isfinite(ch.low):
        out["low"] = float(ch.low)
    if math.isfinite(ch.high):
        out["high"] = float(ch.high)
    return out


def _widest(group: Mapping[str, Channel], others: Iterable[Mapping[str, Channel]]
            ) -> dict[str, Channel]:
    """``group``'s channels, in its order, with limits covering the same channels of
    ``others`` (the same plant under other options)."""
    out = dict(group)
    for other in others:
        for name, ch in other.items():
            if name in out:
                mine = out[name]
                out[name] = dataclasses.replace(mine, low=min(mine.low, ch.low),
                                                high=max(mine.high, ch.high))
    return out


def modbus_map_data(machine: str, plant: Plant, also: Sequence[Plant] = ()
                    ) -> dict[str, Any]:
    """``also``: the same plant under other options, whose channel limits the map covers."""
    channels: dict[str, Any] = {}
    inputs = _widest(plant.inputs, (p.inputs for p in also))
    outputs = _widest(plant.outputs, (p.outputs for p in also))
    for table, group, access in (("holding", inputs, "rw"), ("input", outputs, "r")):
        for i, ch in enumerate(group.values()):
            entry: dict[str, Any] = {"table": table, "address": 2 * i, "type": "float32",
                                     "word_order": "big", "byte_order": "big",
                                     "scale": 1.0, "offset": 0.0, "unit": ch.unit,
                                     "access": access, **_limits(ch)}
            if ch.description:
                entry["description"] = ch.description
            channels[ch.name] = entry
    return {"machine": machine, "url": DEFAULT_MODBUS_URL, "device_id": DEFAULT_DEVICE_ID,
            "channels": channels}


def modbus_map_text(machine: str, plant: Plant, also: Sequence[Plant] = ()) -> str:
    return header(machine) + yaml.safe_dump(modbus_map_data(machine, plant, also),
                                            sort_keys=False)


def _chunks(channels: Iterable[Channel]) -> list[list[Channel]]:
    items = list(channels)
    return [items[i:i + SIGNALS_PER_FRAME] for i in range(0, len(items), SIGNALS_PER_FRAME)]


def _signal(ch: Channel, start: int) -> Signal:
    return Signal(ch.name, start, 32,
                  conversion=BaseConversion.factory(scale=1, offset=0, is_float=True),
                  minimum=ch.low if math.isfinite(ch.low) else None,
                  maximum=ch.high if math.isfinite(ch.high) else None,
                  unit=ch.unit or None, comment=ch.description or None)


def _frames(prefix: str, base: int, channels: Iterable[Channel], sender: str,
            cycle_ms: int | None) -> list[Message]:
    return [Message(base + k, f"{prefix}{k + 1}", 8,
                    [_signal(ch, 32 * j) for j, ch in enumerate(chunk)],
                    senders=[sender], cycle_time=cycle_ms)
            for k, chunk in enumerate(_chunks(channels))]


def command_frames(plant: Plant) -> list[str]:
    return [f"Command{k + 1}" for k in range(len(_chunks(plant.inputs.values())))]


def dbc_text(machine: str, plant: Plant, also: Sequence[Plant] = ()) -> str:
    cycle = max(1, round(plant.dt * 1000))
    inputs = _widest(plant.inputs, (p.inputs for p in also))
    outputs = _widest(plant.outputs, (p.outputs for p in also))
    messages = (_frames("Command", COMMAND_BASE_ID, inputs.values(), "Tuner", None)
                + _frames("Status", STATUS_BASE_ID, outputs.values(), "Plant", cycle))
    db = Database(messages, nodes=[Node("Tuner"), Node("Plant")])
    return str(db.as_dbc_string())


def can_map_data(machine: str, plant: Plant) -> dict[str, Any]:
    return {"machine": machine, "interface": DEFAULT_CAN_INTERFACE,
            "channel": DEFAULT_CAN_GROUP, "bus_options": {"port": DEFAULT_CAN_PORT},
            "dbc": f"{machine}.dbc",
            "commands": {name: {} for name in command_frames(plant)},
            "stale_after": DEFAULT_STALE_AFTER}


def can_map_text(machine: str, plant: Plant) -> str:
    return header(machine) + yaml.safe_dump(can_map_data(machine, plant), sort_keys=False)


def option_variants(machine: str) -> list[Plant]:
    """The plant as each built-in simulated profile builds it (options included)."""
    from carlatune.machines import profile_machines

    return [m.build() for m in profile_machines(machine) if m.options]


def generated_files(machine: str, plant: Plant | None = None) -> dict[str, str]:
    """File name -> content of every map file of one machine (``plant`` given: that plant
    alone; else the registered plant with its defaults and its profiles' options)."""
    p = plant if plant is not None else make_plant(machine)
    also = option_variants(machine) if plant is None else []
    return {f"{machine}.modbus.yaml": modbus_map_text(machine, p, also),
            f"{machine}.can.yaml": can_map_text(machine, p),
            f"{machine}.dbc": dbc_text(machine, p, also)}
