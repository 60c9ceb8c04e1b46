"""``carlatune bench startup``: how long the command line takes to answer, next to Python.

Each command runs ``--runs`` times in a fresh interpreter (this one, ``sys.executable``),
the commands taking turns so that load on a shared machine hits them alike; the table
gives each one's median wall time and its ratio to the median of ``python -c pass``
measured in the same run. ``carlatune`` runs as its console script does (``from
carlatune.cli import main; main()``). The commands measured answer without touching a
machine: ``--help``, and a misspelled profile name (refused with exit 2). A ratio near 1
means the command line costs little beyond the interpreter; ``python -c "import numpy"``
is shown for scale.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from typing import Any

import click

from carlatune.bench.tables import table
from carlatune.errors import CarlatuneError

CLI = "import sys; from carlatune.cli import main; sys.argv[0] = 'carlatune'; main()"
REFUSED = "lineer-motor"

#: label -> (arguments after the interpreter, the exit code it must end with)
COMMANDS: dict[str, tuple[list[str], int]] = {
    "python -c pass": (["-c", "pass"], 0),
    'python -c "import numpy"': (["-c", "import numpy"], 0),
    "carlatune --help": (["-c", CLI, "--help"], 0),
    f"carlatune dry-run {REFUSED} (refused)": (["-c", CLI, "dry-run", REFUSED], 2),
}
REFERENCE = "python -c pass"


def once(label: str) -> float:
    """Seconds of wall time of one run of ``label``'s command."""
    args, expected = COMMANDS[label]
    start = time.perf_counter()
    done = subprocess.run([sys.executable, *args], stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True, check=False)
    seconds = time.perf_counter() - start
    if done.returncode != expected:
        last = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise CarlatuneError(f"{label}: exit {done.returncode}, expected {expected}: {last}")
    return seconds


def bench(runs: int) -> dict[str, Any]:
    times: dict[str, list[float]] = {label: [] for label in COMMANDS}
    for _ in range(runs):
        for label in COMMANDS:
            times[label].append(once(label))
    reference = statistics.median(times[REFERENCE])
    return {"settings": {"runs": runs, "python": sys.version.split()[0]},
            "commands": {label: {"median_s": statistics.median(t), "min_s": min(t),
                                 "ratio": statistics.median(t) / reference, "runs_s": t}
                         for label, t in times.items()}}


def render(result: dict[str, Any]) -> str:
    s = result["settings"]
    rows = [[label, f"{r['median_s'] * 1e3:.1f}", f"{r['min_s'] * 1e3:.1f}",
             f"{r['ratio']:.2f}"] for label, r in result["commands"].items()]
    return table(f"carlatune bench startup  (settings: {json.dumps(s)}); medians of "
                 f"{s['runs']} runs each, interleaved",
                 ["command", "median ms", "min ms", f"x {REFERENCE}"], rows)


@click.command("startup", help=__doc__.split("\n\n")[0])
@click.option("--runs", type=click.IntRange(1), default=21, show_default=True,
              help="Runs of each command.")
@click.option("--quick", is_flag=True, help="A smoke test: 3 runs each.")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
def command(runs: int, quick: bool, as_json: bool) -> None:
    result = bench(3 if quick else runs)
    click.echo(json.dumps(result, indent=1) if as_json else render(result))
