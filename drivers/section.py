"""Checked reads of a driver's profile section or map file: every error names the key.

The field-bus drivers validate nested mappings (``driver.modbus.map.kp.address``); these
helpers keep that to one line per key and give every error the same shape: the key path
(and, for a value read from a map file, the file and line), what was expected and what was
found, and a "did you mean" for unknown keys.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from carlatune.drivers import referenced

from carlatune.errors import ProfileError
from carlatune.names import suggest
from carlatune.yamlload import Path_, YamlDoc, shown


@dataclass(frozen=True)
class Place:
    """Where a value is, as errors name it: its key path (``driver.modbus.map.kp``) and,
    for a value read from a YAML file (a map), the file and the line of the key."""

    key: str = ""
    doc: YamlDoc | None = None
    #: the key path inside ``doc``
    at: Path_ = ()

    @classmethod
    def top(cls, doc: YamlDoc) -> Place:
        """The top of a loaded file: its keys are named from there (``channels.kp``)."""
        return cls("", doc)

    def child(self, name: str | int) -> Place:
        key = f"{self.key}.{name}" if self.key else str(name)
        return Place(key, self.doc, (*self.at, name))

    def error(self, message: str, *, keyed: bool = True) -> ProfileError:
        """``keyed=False``: the message names the key itself (only file and line are added)."""
        key = self.key or None if keyed else None
        if self.doc is None:
            return ProfileError(message, key=key)
        return ProfileError(message, path=self.doc.source, line=self.doc.line_of(self.at),
                            key=key)

    def __str__(self) -> str:
        return self.key


def place_of(where: str | Place) -> Place:
    """A key path given as text (``driver.modbus.map``) as a :class:`Place`."""
    return where if isinstance(where, Place) else Place(where)


class Section:
    """A mapping read at a key path (``driver.modbus``), refusing keys it does not know.

    ``origins``: the place of a key whose value came from elsewhere (a map file's key merged
    under the profile's), so that its errors name that file and line."""

    def __init__(self, data: Any, where: str | Place, known: Collection[str], *,
                 origins: Mapping[str, Place] | None = None) -> None:
        self.where = place_of(where)
        self.origins = dict(origins or {})
        if not isinstance(data, Mapping):
            raise self.where.error(f"must be a mapping, not {type(data).__name__}")
        self.data: Mapping[str, Any] = data
        self.path = self.where.key
        for key in data:
            if not isinstance(key, str) or key not in known:
                raise self.place(str(key)).error(
                    f"unknown key{suggest(str(key), known)}; known: "
                    f"{', '.join(sorted(known))}")

    def place(self, name: str) -> Place:
        """Where the value of ``name`` is, for its errors: in the map file it came from, or
        here."""
        return self.origins.get(name) or self.where.child(name)

    def key(self, name: str) -> str:
        """The key path of ``name`` under this section (``driver.can.dbc``), wherever its
        value came from: what the run directory records a file by."""
        return self.where.child(name).key

    def has(self, name: str) -> bool:
        return self.data.get(name) is not None

    def error(self, name: str, message: str) -> ProfileError:
        return self.place(name).error(message)

    def raw(self, name: str, default: Any = None) -> Any:
        value = self.data.get(name)
        return default if value is None else value

    def string(self, name: str, default: str | None = None) -> str:
        value = self.raw(name, default)
        if value is None:
            raise self.error(name, "required")
        if not isinstance(value, str) or not value:
            raise self.error(name, f"expected a non-empty string, got {shown(value)}")
        return value

    def choice(self, name: str, choices: Collection[str], default: str | None = None) -> str:
        value = self.string(name, default)
        if value not in choices:
            raise self.error(name, f"{shown(value)} is not one of {', '.join(sorted(choices))}"
                                   f"{suggest(value, choices)}")
        return value

    def number(self, name: str, default: float | None = None, *, low: float = -math.inf,
               high: float = math.inf, positive: bool = False) -> float:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(name, f"expected a number, got {shown(value)}")
        v = float(value)
        if not math.isfinite(v) or v < low or v > high or (positive and v <= 0):
            bound = "> 0" if positive else f"in [{low:g}, {high:g}]"
            raise self.error(name, f"{v:g} is not {bound}")
        return v

    def integer(self, name: str, default: int | None = None, *, low: int = 0,
                high: int = 2**31) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected an integer, got {shown(value)}")
        if not low <= value <= high:
            raise self.error(name, f"{value} is not in [{low}, {high}]")
        return value

    def flag(self, name: str, default: bool) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {shown(value)}")
        return value

    def mapping(self, name: str) -> Mapping[str, Any]:
        value = self.raw(name, {})
        if not isinstance(value, Mapping):
            raise self.error(name, f"expected a mapping, got {type(value).__name__}")
        return value

    def file(self, name: str, base_dir: Path, default: str | None = None) -> Path:
        """A file name relative to ``base_dir`` (the profile's folder) that must exist.

        Reported to :mod:`carlatune.drivers.referenced` (the run directory keeps a copy);
        while a run resumes, the copy is returned instead."""
        path = Path(self.string(name, default)).expanduser()
        copy = referenced.copy_of(self.key(name))
        if copy is not None:
            return copy
        if not path.is_absolute():
            path = base_dir / path
        if not path.is_file():
            raise self.error(name, f"no such file: {path}")
        referenced.found(self.key(name), path)
        return path
