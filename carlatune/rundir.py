"""The run directory: one folder per tuning run, written so that a crash loses nothing.

::

    RUN_DIR/
      profile.yaml      exact copy of the profile text the run uses
      meta.json         mode, seed, trial budget, profile hash, tool version, times
      journal.jsonl     one line per trial, appended, flushed and fsynced
      checkpoint.json   the learner's state after a told trial (atomic replace; a cache
                        of the journal, see below)
      policy.jsonl      the policy's mean, std and convergence after each of the first 300
                        learning trials, then thinning out, and after the last (for
                        reports; after a resume the last line of an index counts)
      signals/NNNN.npz  the recorded signals of each trial
      gains.yaml        the export, written at the end
      lock              held (flock) by the process working on the run

Every whole-file write goes to a temporary file in the same folder and is renamed over the
target, so a reader sees the old file or the new one, never half of one. The journal is
the run's record and is fsynced line by line; the rest can be rebuilt from it or is only
there for reports (the checkpoint: resume re-tells the journaled trials it had not seen;
the signals and policy lines: a report notes what is missing), so those are not fsynced
one by one: at a dry run's speed the fsyncs cost more than the trials. A kill -9 loses
none of them (the page cache outlives the process); only a power cut can cost the last
few seconds of signals.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import tempfile
import zipfile
from pathlib import Path
from typing import IO, Any

import numpy as np

from carlatune.errors import RunLocked, UsageError

log = logging.getLogger("carlatune.rundir")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: Path, data: str | bytes, *, durable: bool = True) -> None:
    """Write then rename: the target is either its old content or all of ``data``.

    ``durable`` also fsyncs the file and its folder, so the new content survives a power
    cut once this returns."""
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        # mkstemp makes 0600 files; a gains file or report is meant to be shared like any
        # file the user writes, so give it the permissions of open() under the umask
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, mode) as fh:
            fh.write(data)
            fh.flush()
            if durable:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    if durable:
        _fsync_dir(path.parent)


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class RunDir:
    """A run directory, locked for the lifetime of the object's ``with`` block."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._lock: IO[str] | None = None

    # -- creation and locking -------------------------------------------------------------
    @classmethod
    def create(cls, path: Path, profile_text: str, meta: dict[str, Any]) -> RunDir:
        if path.exists() and any(path.iterdir()):
            raise UsageError(f"{path}: run directory exists and is not empty "
                             "(use 'carlatune resume' to continue it)")
        path.mkdir(parents=True, exist_ok=True)
        (path / "signals").mkdir(exist_ok=True)
        run = cls(path)
        atomic_write(path / "profile.yaml", profile_text)
        run.write_json("meta.json", meta)
        return run

    @classmethod
    def existing(cls, path: Path) -> RunDir:
        for name in ("profile.yaml", "meta.json"):
            if not (path / name).is_file():
                raise UsageError(f"{path}: not a run directory (no {name})")
        return cls(path)

    def __enter__(self) -> RunDir:
        fh = open(self.path / "lock", "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            raise RunLocked(f"{self.path}: another carlatune process is working on this "
                            "run") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        self._lock = fh
        return self

    def __exit__(self, *exc: object) -> None:
        if self._lock is not None:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None

    # -- files ------------------------------------------------------------------------------
    @property
    def journal_path(self) -> Path:
        return self.path / "journal.jsonl"

    def write_json(self, name: str, data: Any) -> None:
        atomic_write(self.path / name, json.dumps(data, indent=1, sort_keys=True) + "\n")

    def read_json(self, name: str) -> Any:
        target = self.path / name
        try:
            return json.loads(target.read_text())
        except FileNotFoundError:
            return None
        except json.JSONDecodeError as err:
            raise UsageError(f"{target}: corrupt JSON: {err}") from err

    def meta(self) -> dict[str, Any]:
        meta = self.read_json("meta.json")
        if not isinstance(meta, dict):
            raise UsageError(f"{self.path}/meta.json: not a run's metadata")
        return meta

    def profile_text(self) -> str:
        return (self.path / "profile.yaml").read_text()

    def save_signals(self, trial: int, signals: dict[str, np.ndarray]) -> None:
        import io

        buf = io.BytesIO()
        np.savez_compressed(buf, **signals)  # type: ignore[arg-type]
        atomic_write(self.path / "signals" / f"{trial:04d}.npz", buf.getvalue(),
                     durable=False)

    def load_signals(self, trial: int) -> dict[str, np.ndarray] | None:
        target = self.path / "signals" / f"{trial:04d}.npz"
        if not target.is_file():
            return None
        try:
            with np.load(target) as data:
                return {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
            # signals are not fsynced one by one: a power cut can leave a torn file
            log.warning("%s: unreadable signals, left out (%s)", target, err)
            return None
