"""The lock on a machine: one carlatune process at a time drives one machine from this host.

Two tuners on one machine would each learn from the other's trials and each end "ok". So
``run``, ``resume`` and ``apply`` take an exclusive lock keyed by the machine's bus
address (:meth:`Driver.lock_key`: a Modbus device's normalized url and device id, a CAN
bus's interface, channel and options) before their first read of the machine, and hold
it until the values from before the run are put back. A dry run, whose plant is its own,
takes none. The second process is refused (:class:`MachineLocked`, exit 6) with the
holder's pid and run directory, before it opens or writes anything.

This is not the run directory's lock (:mod:`carlatune.rundir`), which keeps two
processes off one run's files: this one keeps two runs off one machine.

The lock is a file per machine in a per-user folder (:func:`lock_dir`:
``$CARLATUNE_LOCK_DIR``, else ``$XDG_RUNTIME_DIR/carlatune``, else
``<tmp>/carlatune-<uid>``) held with ``flock``, so the kernel lets go of it when its
holder dies, however it dies. The file says who holds it (pid, command, run directory,
address, since when); one left behind by a process that died without releasing it
(``kill -9``) is taken over with a warning naming that pid.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import fcntl
import hashlib
import json
import logging
import os
import stat
import tempfile
import time
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

from carlatune.errors import MachineLocked, UsageError

if TYPE_CHECKING:
    from carlatune.drivers.base import Driver

log = logging.getLogger("carlatune.machinelock")

#: the environment variable that names the folder of the machine locks
ENV = "CARLATUNE_LOCK_DIR"
#: reads of a held lock's file before its holder is reported as unknown: a holder writes
#: its name right after it takes the lock, so a reader may come in between
HOLDER_READS = 10
HOLDER_PAUSE = 0.01


def lock_dir() -> Path:
    """The folder of this user's machine locks."""
    given = os.environ.get(ENV)
    if given:
        return Path(given)
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime:
        return Path(runtime) / "carlatune"
    return Path(tempfile.gettempdir()) / f"carlatune-{os.getuid()}"


def _prepare(folder: Path) -> None:
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        info = folder.stat()
    except OSError as err:
        raise UsageError(f"{folder}: cannot make the folder of the machine locks: "
                         f"{err.strerror} (set {ENV} to another folder)") from None
    # in a shared tmp folder another user could have made it first, and could then remove
    # or hold the locks: refuse to rely on a folder that is not this user's alone
    if info.st_uid != os.getuid() or info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise UsageError(f"{folder}: the folder of the machine locks belongs to another "
                         f"user or is writable by others (set {ENV} to a folder of "
                         "your own)")


def _read(fd: int) -> dict[str, Any] | None:
    """What a lock file says of its holder (None: empty, or not written whole yet)."""
    data = os.pread(fd, 65536, 0)
    if not data.strip():
        return None
    try:
        holder = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    return holder if isinstance(holder, dict) else None


def describe(holder: dict[str, Any] | None) -> str:
    """"pid 4242, run into runs/x since 2025-01-01T10:00:00+00:00"."""
    if holder is None:
        return "a process that has not said who it is yet"
    parts = [f"pid {holder.get('pid', '?')}"]
    if holder.get("command"):
        parts.append(f"carlatune {holder['command']} of {holder.get('run_dir', '?')}")
    if holder.get("since"):
        parts.append(f"since {holder['since']}")
    return ", ".join(parts)


def _alive(pid: object) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class MachineLock:
    """The lock on one machine, re-entrant within its process (the command takes it before
    its confirmation prompt, the session again around the run)."""

    def __init__(self, key: str, address: str, *, run_dir: Path, command: str) -> None:
        #: what identifies the machine (the file's name is its hash)
        self.key = key
        #: how messages name the machine
        self.address = address
        self.run_dir = run_dir
        self.command = command
        self._fd: int | None = None
        self._path: Path | None = None
        self._depth = 0

    @property
    def path(self) -> Path:
        digest = hashlib.sha256(self.key.encode()).hexdigest()[:24]
        return lock_dir() / f"machine-{digest}.lock"

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __enter__(self) -> MachineLock:
        if self._depth == 0:
            self.acquire()
        self._depth += 1
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._depth -= 1
        if self._depth == 0:
            self.release()

    def acquire(self) -> None:
        """Take the lock, or raise :class:`MachineLocked` naming its holder."""
        path = self.path
        _prepare(path.parent)
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = self._holder(fd)
                os.close(fd)
                raise MachineLocked(
                    f"{self.address}: another carlatune process is working on this "
                    f"machine ({describe(holder)}); nothing was written: wait for it to "
                    f"end (lock {path})") from None
            except BaseException:
                os.close(fd)
                raise
            # a holder that let go removed the file: the one just locked may be that old
            # file, no longer the lock anyone else opens; then take the path's new one
            try:
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        left = _read(fd)
        if left is not None and left.get("pid") != os.getpid():
            how = "no longer running" if not _alive(left.get("pid")) else \
                "no longer holding it"
            log.warning("%s: took over the machine lock left by %s, which is %s (lock %s)",
                        self.address, describe(left), how, path)
        me = {"pid": os.getpid(), "command": self.command,
              "run_dir": str(self.run_dir.resolve()), "address": self.address,
              "key": self.key,
              "since": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(me) + "\n").encode(), 0)
        self._fd, self._path = fd, path

    def _holder(self, fd: int) -> dict[str, Any] | None:
        for _ in range(HOLDER_READS):
            holder = _read(fd)
            if holder is not None:
                return holder
            time.sleep(HOLDER_PAUSE)
        return None

    def release(self) -> None:
        fd, path = self._fd, self._path
        if fd is None or path is None:
            return
        self._fd = self._path = None
        try:
            # remove the file while still holding it, so that nobody takes a lock on a
            # file that is about to go (acquire checks it locked the path's file)
            with contextlib.suppress(FileNotFoundError):
                if os.stat(path).st_ino == os.fstat(fd).st_ino:
                    os.unlink(path)
        finally:
            os.close(fd)


__all__ = ["ENV", "MachineLock", "describe", "lock_dir"]


def lock_for(driver: Driver, *, run_dir: Path, command: str) -> MachineLock | None:
    """The lock ``command`` takes on the machine ``driver`` talks to, keyed by its bus
    address; None for a driver with no bus (a simulated plant is its own)."""
    key = driver.lock_key()
    if key is None:
        return None
    return MachineLock(key, driver.address() or key, run_dir=run_dir, command=command)
