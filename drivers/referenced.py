"""The files a profile refers to, recorded while its driver is built (for the run directory).

A driver section names files (a register map, a DBC, a map's own DBC) and a field-bus
profile's dry run loads the simulated profile its ``machine`` names. A run directory keeps
a copy of each, so that a resumed run reads exactly what the run began with, whatever
became of the originals. Building a driver happens inside :func:`recording`: every file
resolved there is reported here by its key path (``driver.modbus.map``, ``machine``), with
its content as it was found. :meth:`Section.file <carlatune.drivers.section.Section.file>`
reports its files itself; a driver that finds files another way calls :func:`copy_of` and
:func:`found` the same way. Outside :func:`recording` both do nothing, so building a driver
anywhere else (``carlatune serve``, the benchmarks) is unchanged.

A context variable rather than an argument, so ``Driver.from_config`` keeps its signature.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from pathlib import Path

from carlatune.errors import ProfileError


@dataclass(frozen=True)
class Referenced:
    """A file a profile referred to: where it was found and its content then."""

    path: Path
    data: bytes


@dataclass
class _Record:
    #: a resumed run's copies, by key; None while a new run is planned
    copies: Mapping[str, Path] | None
    found: dict[str, Referenced] = field(default_factory=dict)


_record: ContextVar[_Record | None] = ContextVar("carlatune_referenced_files", default=None)


@contextmanager
def recording(copies: Mapping[str, Path] | None = None) -> Iterator[dict[str, Referenced]]:
    """Record the files resolved in the block, by key path, into the dict it yields.

    With ``copies`` (a resumed run's), each key among them resolves to its copy instead,
    and a file resolved at any other key is refused: the run directory would not hold it.
    """
    record = _Record(copies)
    token = _record.set(record)
    try:
        yield record.found
    finally:
        _record.reset(token)


def copy_of(key: str) -> Path | None:
    """The copy to read instead of the file at ``key``: set only while a run resumes."""
    record = _record.get()
    if record is None or record.copies is None:
        return None
    return record.copies.get(key)


def found(key: str, path: Path) -> None:
    """``path`` was resolved at ``key`` and is about to be read: record it (its content as
    of now, so the run keeps what its driver was built from)."""
    record = _record.get()
    if record is None:
        return
    if record.copies is not None:
        raise ProfileError(f"{path}: the run directory holds no copy of this file (the run "
                           "did not read it when it began)", key=key)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ProfileError(f"{path}: cannot read: {err.strerror}", key=key) from None
    record.found[key] = Referenced(path.absolute(), data)
