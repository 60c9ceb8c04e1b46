"""The run directory: one folder per tuning run, written so that a crash loses nothing.

::

    RUN_DIR/
      profile.yaml      exact copy of the profile text the run uses
      files/            a copy of each file the run's driver was built from: register map,
                        DBC (also one a CAN map names), and for a field-bus profile's dry
                        run the simulated profile its ``machine`` names; each named after
                        its key path and keeping its suffix (driver.modbus.map.yaml,
                        driver.can.dbc.dbc, machine.yaml)
      meta.json         mode, seed, trial budget, profile hash, tool version, times, and
                        ``files``: {key: {original, copy, sha256}}
      journal.jsonl     one line per trial, appended, flushed and fsynced
      checkpoint.json   the learner's state after a told trial (atomic replace; a cache
                        of the journal, see below)
      policy.jsonl      the policy's mean, std and convergence after each of the first 300
                        learning trials, then thinning out, and after the last (for
                        reports; after a resume the last line of an index counts)
      signals/NNNN.npz  the recorded signals of each trial
      gains.yaml        the export, written at the end
      apply.jsonl       carlatune apply's record: what the machine held, what was written
      lock              held (flock) by the process working on the run, with its pid:
                        taken before any other file is written; a regular file, never
                        followed through a symlink

A run needs nothing outside its folder: resume builds the driver from the copies in files/,
each checked against its sha256 (and profile.yaml against the profile hash), so the
originals can be moved, edited or deleted; report and export read only profile.yaml, meta,
journal, checkpoint, policy and signals.

Every whole-file write goes to a temporary file in the same folder and is renamed over the
target, so a reader sees the old file or the new one, never half of one. The journal is
the run's record and is fsynced line by line; the rest can be rebuilt from it or is only
there for reports (the checkpoint: resume re-tells the journaled trials it had not seen;
the signals and policy lines: a report notes what is missing), so those are not fsynced
one by one: at a dry run's speed the fsyncs cost more than the trials. A kill -9 loses
none of them (the page cache outlives the process); only a power cut can cost the last
few seconds of signals. The temporary files a kill in the middle of a write leaves are
removed by the next process that takes the lock.

The folder defends itself against what is not a crash (docs/safety.md, "The run
directory"): a second process on it, a lock that is a symlink, edited copies, a journal
with a line deleted, repeated or moved (:func:`carlatune.journal.read_run_journal`), a
profile name that would put the folder elsewhere (:func:`dir_name`).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import fcntl
import hashlib
import json
import logging
import os
import re
import stat
import tempfile
import unicodedata
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from carlatune.errors import RunLocked, UsageError

if TYPE_CHECKING:
    from carlatune.drivers.referenced import Referenced

log = logging.getLogger("carlatune.rundir")

#: the folder of the copies of the files a run's profile refers to
FILES = "files"
#: the file a process working on the run holds a lock on (flock), with its pid
LOCK = "lock"
#: the temporary file of an :func:`atomic_write` of the file it names (mkstemp's names)
_TEMPORARY = re.compile(r"\.(.+)\.[A-Za-z0-9_]{8}\.tmp")
#: the files of a run's top folder that its own process writes whole (a temporary file of
#: another is someone else's: an export or report of the user's may be writing it)
_OWN = frozenset({"profile.yaml", "meta.json", "checkpoint.json", "gains.yaml"})


def _others(path: Path) -> bool:
    """Whether ``path`` holds anything but a lock file (the one a process that was refused,
    or that died before writing, leaves)."""
    try:
        with os.scandir(path) as entries:
            return any(entry.name != LOCK for entry in entries)
    except FileNotFoundError:
        return False


def _not_a_lock(target: Path, st: os.stat_result) -> str:
    what = ("a symlink" if stat.S_ISLNK(st.st_mode) else
            "a folder" if stat.S_ISDIR(st.st_mode) else
            f"a file with {st.st_nlink} links" if stat.S_ISREG(st.st_mode) else
            "not a regular file")
    return (f"{target}: {what}, not a run's lock: refused (remove it if no carlatune "
            "process works on the run)")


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


def copy_name(key: str, original: Path, taken: set[str]) -> str:
    """A flat file name for the copy of the file at ``key``: the key, made safe, with the
    original's suffix (cantools picks a database's format by it), unique among ``taken``."""
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", key).strip("._") or "file"
    suffix = re.sub(r"[^A-Za-z0-9.]+", "", original.suffix)
    name, n = stem + suffix, 1
    while name in taken:
        n += 1
        name = f"{stem}-{n}{suffix}"
    return name


#: where a run directory goes when no ``--out`` is given
RUNS = Path("runs")
#: the longest directory name a profile's name makes, in UTF-8 bytes (a file system allows
#: 255, and the time stamp follows)
NAME_BYTES = 96


def dir_name(profile_name: str) -> str:
    """A profile's name as one directory name inside :data:`RUNS`: path separators,
    whitespace, NUL and other control or invisible characters become ``_``, leading dots go
    (so ``..`` or ``../../x`` names no folder above), and it is cut to NAME_BYTES. Any other
    character (``$``, quotes, ``<``, non-ASCII letters) is kept: a path is data to every
    part of carlatune, never a shell word or a pattern."""
    safe = "".join("_" if c in "/\\" or c.isspace() or unicodedata.category(c)[0] == "C"
                   else c for c in profile_name).lstrip(".")
    cut = safe.encode("utf-8")[:NAME_BYTES].decode("utf-8", errors="ignore")
    return cut or "run"


def start_values(meta: Mapping[str, Any]) -> dict[str, float] | None:
    """The start values a run's meta.json records (``--start``; None: none): where the
    learner starts, and what the start trial measures."""
    values = (meta.get("start") or {}).get("values")
    return {str(n): float(v) for n, v in values.items()} if values else None


def default_path(profile_name: str, runs: Path = RUNS) -> Path:
    """``runs/<name>-<time>``, with ``-2``, ``-3``, ... while taken; always a folder
    directly inside ``runs``, whatever the name (:func:`dir_name`)."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = runs / f"{dir_name(profile_name)}-{stamp}"
    path, n = base, 1
    while path.exists():
        n += 1
        path = base.with_name(f"{base.name}-{n}")
    return path


class RunDir:
    """A run directory, locked for the lifetime of the object's ``with`` block."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._lock: IO[str] | None = None

    # -- creation and locking -------------------------------------------------------------
    @classmethod
    def create(cls, path: Path, profile_text: str, meta: dict[str, Any],
               files: Mapping[str, Referenced] | None = None) -> RunDir:
        """A new run directory, returned locked (its ``with`` block, or :meth:`release`,
        lets go): the lock first, then the profile, a copy of each file it refers to
        (``files``, by key path; recorded in meta.json under ``files``), then meta.json,
        last, so a folder with a meta.json holds everything its run reads. Of two
        processes creating one folder at once, one writes and the other is refused
        (:class:`RunLocked`) having written nothing."""
        if path.exists() and not path.is_dir():
            raise UsageError(f"{path}: not a folder: a run directory is one")
        if _others(path) and not (path / LOCK).exists():
            # someone's folder, not a run's: not even a lock file is written into it
            raise UsageError(f"{path}: run directory exists and is not empty "
                             "(use 'carlatune resume' to continue it)")
        path.mkdir(parents=True, exist_ok=True)
        run = cls(path)
        run._acquire()
        try:
            if _others(path):  # a run began here, or another process made it first
                raise UsageError(f"{path}: run directory exists and is not empty "
                                 "(use 'carlatune resume' to continue it)")
            run._mark()
            (path / "signals").mkdir(exist_ok=True)
            atomic_write(path / "profile.yaml", profile_text.encode("utf-8"))
            if files is not None:
                meta = {**meta, "files": run._copy_files(files)}
            run.write_json("meta.json", meta)
        except BaseException:
            run.release()
            raise
        return run

    def _copy_files(self, files: Mapping[str, Referenced]) -> dict[str, dict[str, str]]:
        folder = self.path / FILES
        if files:
            folder.mkdir(exist_ok=True)
        taken: set[str] = set()
        entries: dict[str, dict[str, str]] = {}
        for key, ref in sorted(files.items()):
            name = copy_name(key, ref.path, taken)
            taken.add(name)
            atomic_write(folder / name, ref.data)
            entries[key] = {"original": str(ref.path), "copy": f"{FILES}/{name}",
                            "sha256": hashlib.sha256(ref.data).hexdigest()}
        return entries

    @classmethod
    def existing(cls, path: Path) -> RunDir:
        for name in ("profile.yaml", "meta.json"):
            if not (path / name).is_file():
                raise UsageError(f"{path}: not a run directory (no {name})")
        return cls(path)

    def __enter__(self) -> RunDir:
        if self._lock is None:  # a run directory :meth:`create` made is locked already
            self._acquire()
            self._mark()
            self._clear_temporaries()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def release(self) -> None:
        if self._lock is not None:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None

    def _acquire(self) -> None:
        """Take the lock; the file is opened without following a symlink and must be a
        regular file of one link, so the lock can never truncate a file elsewhere."""
        target = self.path / LOCK
        try:
            st = os.lstat(target)
        except FileNotFoundError:
            st = None
        if st is not None and not (stat.S_ISREG(st.st_mode) and st.st_nlink == 1):
            raise UsageError(_not_a_lock(target, st))
        try:
            fd = os.open(target, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK
                         | os.O_CLOEXEC, 0o666)
        except OSError as err:
            if err.errno == errno.ELOOP:  # made a symlink since the lstat
                raise UsageError(f"{target}: a symlink, not a run's lock: refused (remove "
                                 "it if no carlatune process works on the run)") from None
            raise
        fh = os.fdopen(fd, "r+")
        try:
            st = os.fstat(fd)
            if not (stat.S_ISREG(st.st_mode) and st.st_nlink == 1):
                raise UsageError(_not_a_lock(target, st))
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            raise RunLocked(f"{self.path}: another carlatune process is working on this "
                            "run") from None
        except BaseException:
            fh.close()
            raise
        self._lock = fh

    def _mark(self) -> None:
        """Say in the lock file which process holds it (for a person looking)."""
        assert self._lock is not None
        self._lock.seek(0)
        self._lock.truncate()
        self._lock.write(f"{os.getpid()}\n")
        self._lock.flush()

    def _clear_temporaries(self) -> None:
        """Remove what a kill in the middle of :func:`atomic_write` left: its temporary
        files. Only under the lock, where no other process is writing one."""
        for folder, own in ((self.path, _OWN), (self.path / "signals", None),
                            (self.path / FILES, None)):
            try:
                names = os.listdir(folder)
            except (FileNotFoundError, NotADirectoryError):
                continue
            for name in names:
                target = folder / name
                match = _TEMPORARY.fullmatch(name)
                if match and (own is None or match[1] in own) and target.is_file() \
                        and not target.is_symlink():
                    log.info("%s: removing a temporary file a killed write left", target)
                    with contextlib.suppress(FileNotFoundError):
                        target.unlink()

    # -- files ------------------------------------------------------------------------------
    @property
    def journal_path(self) -> Path:
        return self.path / "journal.jsonl"

    def write_json(self, name: str, data: Any) -> None:
        # keys in the data's own order, never sorted: a learner's state holds its parameters
        # in the profile's order, and a checkpoint read back in another order would hand
        # one parameter's draws to another (resume then refuses the journal)
        atomic_write(self.path / name, json.dumps(data, indent=1) + "\n")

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
        return (self.path / "profile.yaml").read_text(encoding="utf-8")

    def copies(self) -> dict[str, Path] | None:
        """The run's copies of the files its profile refers to, by key path, each checked
        against the sha256 meta.json records; None for a run made before run directories
        held them."""
        files = self.meta().get("files")
        if files is None:
            return None
        where = f"{self.path / 'meta.json'}: files"
        if not isinstance(files, dict):
            raise UsageError(f"{where}: not a mapping")
        out: dict[str, Path] = {}
        for key, entry in files.items():
            if not (isinstance(entry, dict) and isinstance(entry.get("copy"), str)
                    and isinstance(entry.get("sha256"), str)):
                raise UsageError(f"{where}.{key}: needs a copy and its sha256")
            copy = self.path / entry["copy"]
            what = f"the run's copy of {key} ({entry.get('original', 'its original')})"
            try:
                data = copy.read_bytes()
            except OSError as err:
                raise UsageError(f"{copy}: cannot read {what}: {err.strerror}") from None
            if hashlib.sha256(data).hexdigest() != entry["sha256"]:
                raise UsageError(f"{copy}: {what} was edited: its sha256 is not the one "
                                 "meta.json records; a run resumes only with the files it "
                                 "began with")
            out[key] = copy
        return out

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
