"""``bench peers --ray``: the jobs as tasks on a Ray cluster give the process pool's numbers;
a missing extra, a bad or unreachable address stop with one line and exit 2.

The cluster is a head that ``ray start --head --block`` starts here with 2 CPUs, its
temporary files and authentication token in a folder of its own, stopped by its pid and
removed after the tests.
"""

from __future__ import annotations

import importlib.util
import io
import json
import math
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from carlatune.bench.executor import MISSING_RAY, Executor, JobsLine, run_jobs
from carlatune.cli import main
from carlatune.progress import CLEAR

HAVE_RAY = importlib.util.find_spec("ray") is not None
needs_ray = pytest.mark.skipif(not HAVE_RAY, reason="the ray extra is not installed: "
                               "pip install 'carlatune[ray]'")

#: a fixed function of one parameter and a machine's dry runs (two: NGOpt's CMA-ES runs
#: fcmaes in one dimension and pycma in two, and a worker runs both kinds of job)
SMALL = ("--quick", "--skip-missing", "--only", "rho1", "--only", "double-integrator",
         "--json")
#: waits of 0.5 s for the head to come up, counted (the machine's load varies)
START_ATTEMPTS = 360


def bench(*args: str) -> Any:
    return CliRunner().invoke(main, ["bench", "peers", *args])


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def without_times(value: Any) -> Any:
    """The results less what a clock measured (each job's and the run's seconds)."""
    if isinstance(value, dict):
        return {k: without_times(v) for k, v in value.items() if k != "seconds"}
    if isinstance(value, list):
        return [without_times(v) for v in value]
    return value


@pytest.fixture(scope="module")
def ray_head() -> Iterator[str]:
    """The address of a Ray head with 2 CPUs, started for these tests."""
    if not HAVE_RAY:
        pytest.skip("the ray extra is not installed: pip install 'carlatune[ray]'")
    # short: Ray puts its sockets under it, and a socket's path has at most 107 bytes
    root = Path(tempfile.mkdtemp(prefix="ray-"))
    token = root / "token"
    token.write_text(secrets.token_hex(32))
    port = free_port()
    env = {"RAY_AUTH_TOKEN_PATH": str(token), "RAY_USAGE_STATS_ENABLED": "0",
           "RAY_TMPDIR": str(root)}
    log = root / "head.log"
    with pytest.MonkeyPatch.context() as mp:
        for k, v in env.items():
            mp.setenv(k, v)
        mp.delenv("RAY_ADDRESS", raising=False)
        ray_cli = Path(sys.executable).parent / "ray"
        with log.open("w") as out:
            head = subprocess.Popen(
                [str(ray_cli), "start", "--head", "--block", "--num-cpus", "2",
                 "--port", str(port), "--ray-client-server-port", str(free_port()),
                 "--temp-dir", str(root / "tmp"), "--include-dashboard", "false",
                 "--disable-usage-stats"], stdout=out, stderr=subprocess.STDOUT,
                env={**os.environ, **env})
        try:
            for _ in range(START_ATTEMPTS):
                if "block forever" in log.read_text() or head.poll() is not None:
                    break
                time.sleep(0.5)
            if head.poll() is not None or "block forever" not in log.read_text():
                pytest.fail(f"the Ray head did not start:\n{log.read_text()[-3000:]}")
            yield f"127.0.0.1:{port}"
        finally:
            # --block: the command stops the head's processes when it is terminated
            head.send_signal(signal.SIGTERM)
            try:
                head.wait(timeout=120)
            except subprocess.TimeoutExpired:
                head.kill()
                head.wait()
            shutil.rmtree(root, ignore_errors=True)


@needs_ray
def test_ray_gives_the_numbers_of_the_process_pool(ray_head: str) -> None:
    pool = bench(*SMALL, "--jobs", "2")
    assert pool.exit_code == 0, pool.output
    on_ray = bench(*SMALL, "--ray", ray_head)
    assert on_ray.exit_code == 0, on_ray.output
    a, b = json.loads(pool.stdout), json.loads(on_ray.stdout)
    assert a["settings"]["ray"] is None
    assert b["settings"]["ray"] == ray_head
    assert set(a["problems"]) == {"rho1", "double-integrator"}
    a["settings"].pop("ray")
    b["settings"].pop("ray")
    assert without_times(b) == without_times(a)


@needs_ray
def test_ray_returns_the_results_in_job_order_and_puts_sigterm_back(ray_head: str) -> None:
    before = signal.getsignal(signal.SIGTERM)
    # the largest first: they finish last, yet come back where their jobs stand
    jobs = [4000, 3, 3000, 1, 2000, 7, 1000, 0, 500, 2]
    line = JobsLine(len(jobs), stream=io.StringIO(), enabled=True)
    assert run_jobs(math.factorial, jobs, Executor(ray=ray_head), line) == \
        [math.factorial(n) for n in jobs]
    assert line.done == len(jobs)
    assert signal.getsignal(signal.SIGTERM) is before


@needs_ray
def test_local_starts_an_instance_with_jobs_cpus_and_stops_it(
        ray_head: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # ray_head for its environment: this process's Ray token (read once per process) and
    # the folder Ray writes to
    import ray

    seen: dict[str, Any] = {}
    init = ray.init

    def spy(**kwargs: Any) -> Any:
        seen.update(kwargs)
        return init(**kwargs)

    monkeypatch.setattr(ray, "init", spy)
    jobs = [300, 2, 100, 1]
    assert run_jobs(math.factorial, jobs, Executor(workers=2, ray="local")) == \
        [math.factorial(n) for n in jobs]
    assert seen["address"] == "local"
    assert seen["num_cpus"] == 2
    assert not ray.is_initialized()


@needs_ray
def test_an_unreachable_address_is_one_line_and_exit_2() -> None:
    port = free_port()  # bound and closed again: nobody listens on it
    for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        result = bench("--quick", "--only", "rho1", "--no-machines", "--ray", address)
        assert result.exit_code == 2, result.output
        lines = result.output.strip().splitlines()
        assert lines == [f"carlatune: error: --ray {address}: no Ray cluster answers there "
                         "(Connection refused)"]


@needs_ray
def test_an_address_of_no_form_ray_takes_is_refused() -> None:
    result = bench("--quick", "--only", "rho1", "--no-machines", "--ray", "head-node")
    assert result.exit_code == 2
    assert result.output.strip().splitlines() == [
        "carlatune: error: --ray: expected HOST:PORT, ray://HOST:PORT, 'auto' or 'local', "
        "got 'head-node'"]


def test_without_ray_the_option_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    result = bench("--quick", "--only", "rho1", "--no-machines", "--ray", "auto")
    assert result.exit_code == 2
    assert result.output.strip().splitlines() == [f"carlatune: error: {MISSING_RAY}"]


@pytest.mark.parametrize("workers", [1, 2])
def test_without_ray_option_the_jobs_run_in_the_process_pool(workers: int) -> None:
    jobs = [30, 1, 20, 2]
    stream = io.StringIO()
    line = JobsLine(len(jobs), stream=stream, enabled=True, clock=iter(range(100)).__next__)
    assert run_jobs(math.factorial, jobs, Executor(workers=workers), line) == \
        [math.factorial(n) for n in jobs]
    # a line redrawn per job done, then erased
    drawn = stream.getvalue().split(CLEAR)
    assert drawn[1:] == [f"jobs {k}/4, 0:0{k} elapsed" for k in range(1, 5)] + [""]


def test_the_jobs_line_is_drawn_on_a_terminal_only() -> None:
    stream = io.StringIO()   # not a terminal
    assert run_jobs(math.factorial, [3, 4], 1, JobsLine(2, stream=stream)) == [6, 24]
    assert stream.getvalue() == ""
