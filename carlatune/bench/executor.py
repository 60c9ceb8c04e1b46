"""Where a benchmark's jobs run: in this process, in a pool of worker processes on this
computer, or as tasks on a Ray cluster (``--ray ADDRESS``, the optional ``ray`` extra).

Jobs are pure functions of their arguments, so that each way gives the same results, in
the order of the jobs, whichever worker ran which job before (a library's process-wide
state that a job changes is put back by the job: ``_cma_configs_kept`` in
``carlatune/bench/peers_nevergrad_gp.py``).
"""

from __future__ import annotations

import importlib
import logging
import signal
import socket
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, TextIO

import click

from carlatune.errors import UsageError
from carlatune.progress import CLEAR, clock_text

MISSING_RAY = "--ray needs the ray extra: pip install 'carlatune[ray]'"
#: seconds to wait for a cluster's port to answer before calling it unreachable: ray.init
#: itself retries an address nobody answers on for minutes
PROBE_SECONDS = 5.0
#: addresses ray.init resolves itself rather than connecting to a host and port
NAMED = ("auto", "local")

RAY_HELP = ("Run the jobs as tasks on this Ray cluster (as ray.init takes it): HOST:PORT "
            "of a head, ray://HOST:PORT (Ray Client), 'auto' (the cluster RAY_ADDRESS names "
            "or one running on this computer) or 'local' (a new Ray instance here with "
            "--jobs CPUs). On a cluster Ray schedules one job per CPU and --jobs is not "
            "used. Needs the ray extra.")

ray_option = click.option("--ray", "ray_address", metavar="ADDRESS", default=None,
                          help=RAY_HELP)


@dataclass(frozen=True)
class Executor:
    """``workers`` local processes (1: in this process), or the Ray cluster at ``ray``."""

    workers: int = 1
    ray: str | None = None

    def describe(self) -> str:
        if self.ray is None:
            return f"{self.workers} worker process(es)"
        return f"Ray at {self.ray}"


class JobsLine:
    """A line on a terminal (stderr, as a run's progress line): jobs done of all, and the
    time since the first. Nothing is drawn when the stream is not a terminal (a benchmark's
    output is tables, often redirected), and the line is erased when the jobs are done."""

    def __init__(self, total: int, *, stream: TextIO | None = None,
                 enabled: bool | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.clock = clock
        self.started = clock()
        self.done = 0

    def step(self) -> None:
        self.done += 1
        if self.enabled:
            elapsed = clock_text(self.clock() - self.started)
            self.stream.write(f"{CLEAR}jobs {self.done}/{self.total}, {elapsed} elapsed")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.done:
            self.stream.write(CLEAR)
            self.stream.flush()


def run_jobs(fn: Callable[[Any], Any], jobs: Sequence[Any], where: int | Executor,
             line: JobsLine | None = None) -> list[Any]:
    """``[fn(job) for job in jobs]``, in job order, run where ``where`` says (a number: that
    many local worker processes); ``line`` (by default one on stderr) counts them done."""
    ex = where if isinstance(where, Executor) else Executor(workers=where)
    line = JobsLine(len(jobs)) if line is None else line
    try:
        if ex.ray is not None:
            return _on_ray(fn, jobs, ex.ray, ex.workers, line)
        if ex.workers <= 1:
            out = []
            for j in jobs:
                out.append(fn(j))
                line.step()
            return out
        with ProcessPoolExecutor(max_workers=ex.workers) as pool:
            futures = [pool.submit(fn, j) for j in jobs]
            for _ in as_completed(futures):
                line.step()
            return [f.result() for f in futures]
    finally:
        line.close()


def _import_ray() -> Any:
    try:
        return importlib.import_module("ray")
    except ImportError:
        raise UsageError(MISSING_RAY) from None


def _host_port(address: str) -> tuple[str, int] | None:
    """The host and port an address names (None for 'auto' and 'local')."""
    if address in NAMED:
        return None
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UsageError(f"--ray: expected HOST:PORT, ray://HOST:PORT, 'auto' or 'local', "
                         f"got {address!r}")
    return host.strip("[]"), int(port)


def probe(address: str, seconds: float = PROBE_SECONDS) -> None:
    """Refuse an address whose port does not answer, before ray.init waits on it."""
    where = _host_port(address)
    if where is None:
        return
    try:
        socket.create_connection(where, timeout=seconds).close()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise UsageError(f"--ray {address}: no Ray cluster answers there ({reason})") from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]


def _call(fn: Callable[[Any], Any], job: Any, log_level: int) -> Any:
    # a forked pool worker inherits the caller's level for carlatune's log (a benchmark
    # holds its dry runs' warnings back); a Ray worker is a fresh process and is told it
    logging.getLogger("carlatune").setLevel(log_level)
    return fn(job)


def _on_ray(fn: Callable[[Any], Any], jobs: Sequence[Any], address: str,
            workers: int, line: JobsLine) -> list[Any]:
    ray = _import_ray()
    probe(address)
    # ray.init installs its own SIGTERM handler in this process; the caller's is put back
    sigterm = signal.getsignal(signal.SIGTERM)
    options: dict[str, Any] = {"address": address, "logging_level": logging.WARNING}
    if address == "local":
        options.update(num_cpus=workers, include_dashboard=False)
    try:
        try:
            ray.init(**options)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise UsageError(f"--ray {address}: {_first_line(exc)}") from None
        task = ray.remote(_call)
        level = logging.getLogger("carlatune").level
        refs = [task.remote(fn, job, level) for job in jobs]
        waiting = list(refs)
        while waiting:
            _, waiting = ray.wait(waiting, num_returns=1)
            line.step()
        # ray.get keeps the order of the references: the results come back in job order
        return list(ray.get(refs))
    finally:
        ray.shutdown()
        signal.signal(signal.SIGTERM, sigterm)
