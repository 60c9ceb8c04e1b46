"""Checked reads of a driver's profile section: every error names the key path.

The field-bus drivers validate nested mappings (``driver.modbus.map.kp.address``); these
helpers keep that to one line per key and give every error the same shape: the key path,
what was expected and what was found, and a "did you mean" for unknown keys.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

from carlatune.drivers import referenced

from carlatune.errors import ProfileError
from carlatune.names import suggest


class Section:
    """A mapping read at a key path (``driver.modbus``), refusing keys it does not know."""

    def __init__(self, data: Any, path: str, known: Collection[str]) -> None:
        if not isinstance(data, Mapping):
            raise ProfileError(f"must be a mapping, not {type(data).__name__}", key=path)
        self.data: Mapping[str, Any] = data
        self.path = path
        for key in data:
            if not isinstance(key, str) or key not in known:
                raise ProfileError(f"unknown key{suggest(str(key), known)}; "
                                   f"known: {', '.join(sorted(known))}",
                                   key=f"{path}.{key}")

    def key(self, name: str) -> str:
        return f"{self.path}.{name}"

    def has(self, name: str) -> bool:
        return self.data.get(name) is not None

    def error(self, name: str, message: str) -> ProfileError:
        return ProfileError(message, key=self.key(name))

    def raw(self, name: str, default: Any = None) -> Any:
        value = self.data.get(name)
        return default if value is None else value

    def string(self, name: str, default: str | None = None) -> str:
        value = self.raw(name, default)
        if value is None:
            raise self.error(name, "required")
        if not isinstance(value, str) or not value:
            raise self.error(name, f"expected a non-empty string, got {value!r}")
        return value

    def choice(self, name: str, choices: Collection[str], default: str | None = None) -> str:
        value = self.string(name, default)
        if value not in choices:
            raise self.error(name, f"{value!r} is not one of {', '.join(sorted(choices))}"
                                   f"{suggest(value, choices)}")
        return value

    def number(self, name: str, default: float | None = None, *, low: float = -math.inf,
               high: float = math.inf, positive: bool = False) -> float:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(name, f"expected a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v) or v < low or v > high or (positive and v <= 0):
            bound = "> 0" if positive else f"in [{low:g}, {high:g}]"
            raise self.error(name, f"{v:g} is not {bound}")
        return v

    def integer(self, name: str, default: int | None = None, *, low: int = 0,
                high: int = 2**31) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected an integer, got {value!r}")
        if not low <= value <= high:
            raise self.error(name, f"{value} is not in [{low}, {high}]")
        return value

    def flag(self, name: str, default: bool) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {value!r}")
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
