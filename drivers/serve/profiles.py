"""Field-bus profiles of the served machines, generated from their simulated profiles.

A machine's simulated profile (``profiles/<name>.yaml`` with ``driver: {sim: ...}``) is the
single source of its parameters, signals, trial, reward and learner. Its Modbus and CAN
profiles are the same text with the driver section replaced by the served machine's map
(``driver: {modbus: {map: maps/<plant>.modbus.yaml}}``, likewise ``can``), a name with the
medium appended, and ``machine: <name>``, the simulated profile itself: ``carlatune dry-run
<name>-modbus`` still runs against its plant with its ``options``, and ``carlatune run
<name>-modbus`` against ``carlatune serve <name>``, which serves that same plant with those
same options (:mod:`carlatune.drivers.serve.machine`). The text is edited line by line
rather than re-dumped, so the source's comments survive. Regenerate after editing a simulated
profile::

    python -m carlatune.drivers.serve.profiles          # write profiles/<name>-{modbus,can}.yaml
    python -m carlatune.drivers.serve.profiles --check  # exit 1 if a file is out of date
"""

from __future__ import annotations

import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from carlatune.drivers.serve.generated import (
    differences,
    generator_main,
    write_texts,
)
from carlatune.drivers.serve.maps import HAND_WRITTEN

from carlatune.errors import UsageError
from carlatune.yamlload import parse_yaml, read_text

PROFILES_DIR = Path(__file__).resolve().parents[2] / "profiles"

MEDIA: dict[str, str] = {"modbus": "Modbus", "can": "CAN"}
MARK = "# generated from "  # first line of every generated profile


@dataclass(frozen=True)
class Source:
    """A simulated profile that field-bus profiles are generated from."""

    path: Path
    text: str
    plant: str


def header(source: Path, medium: str) -> str:
    return (f"{MARK}{source.name} by carlatune.drivers.serve.profiles, with the driver\n"
            f"# section of the machine served over {medium} (`carlatune serve`); regenerate with\n"
            f"# `python -m carlatune.drivers.serve.profiles`, do not edit.\n")


def read_source(path: Path) -> Source | None:
    """The profile at ``path`` if field-bus profiles are generated from it: a simulated
    profile (its plant options included: ``serve`` takes the profile's name) of a plant
    whose maps are generated. A plant with hand-written maps (the process plant, served
    with the ``pid-loop`` maps) has hand-written field-bus profiles too: the templates."""
    text = read_text(path, "profile")
    if text.startswith(MARK):
        return None
    data = parse_yaml(text, path).data
    driver = data.get("driver") if isinstance(data, dict) else None
    sim = driver.get("sim") if isinstance(driver, dict) else None
    if not isinstance(sim, dict) or not isinstance(sim.get("plant"), str):
        return None
    if sim["plant"] in HAND_WRITTEN:
        return None
    return Source(path, text, sim["plant"])


def sources(directory: Path) -> list[Source]:
    found = (read_source(p) for p in sorted(directory.glob("*.yaml")))
    return [s for s in found if s is not None]


def _replace_block(lines: list[str], key: str, new: list[str], where: Path) -> list[str]:
    """Replace the top-level ``key:`` line and the indented (or blank) lines under it."""
    pattern = re.compile(rf"^{re.escape(key)}\s*:")
    starts = [i for i, line in enumerate(lines) if pattern.match(line)]
    if len(starts) != 1:
        raise UsageError(f"{where}: expected one top-level {key!r} key, found {len(starts)}")
    first = end = starts[0]
    end += 1
    while end < len(lines) and (lines[end][:1] in (" ", "\t") or not lines[end].strip()):
        end += 1
    # blank lines closing the block stay with what follows
    while end - 1 > first and not lines[end - 1].strip():
        end -= 1
    return [*lines[:first], *new, *lines[end:]]


def _scalar(key: str, value: Any) -> str:
    dumped: str = yaml.safe_dump({key: value}, width=10**6, allow_unicode=True,
                                 sort_keys=False)
    return dumped.rstrip("\n")


def fieldbus_text(source: Source, medium: str) -> str:
    """The ``medium`` profile generated from ``source``."""
    data = parse_yaml(source.text, source.path).data
    name = f"{data['name']}-{medium}"
    lines = source.text.splitlines()
    served = source.path.stem
    lines = _replace_block(lines, "driver", [
        "driver:",
        f"  {medium}:",
        f"    map: maps/{source.plant}.{medium}.yaml   # `carlatune serve {served} "
        f"--{medium}` listens where it points",
    ], source.path)
    lines = _replace_block(lines, "name", [_scalar("name", name)], source.path)
    description = str(data.get("description") or "")
    described = (f"{description} - over {MEDIA[medium]}" if description
                 else f"{source.plant} over {MEDIA[medium]}")
    if "description" in data:
        lines = _replace_block(lines, "description", [_scalar("description", described)],
                               source.path)
    # the machine `serve` serves, and the dry run simulates: the source profile, options and
    # all (a plant's name alone would lose them)
    machine = _scalar("machine", served)
    if "machine" in data:
        lines = _replace_block(lines, "machine", [machine], source.path)
    else:
        at = next(i for i, line in enumerate(lines) if line.startswith("driver:"))
        lines.insert(at, machine)
    return header(source.path, MEDIA[medium]) + "\n".join(lines) + "\n"


def generated_files(directory: Path) -> dict[str, str]:
    """File name -> content of every generated profile for the sources in ``directory``."""
    out: dict[str, str] = {}
    for source in sources(directory):
        for medium in MEDIA:
            out[f"{source.path.stem}-{medium}.yaml"] = fieldbus_text(source, medium)
    return out


def stale_files(directory: Path) -> list[str]:
    """Generated profiles that differ from the generator, are missing, or whose source is
    gone."""
    expected = generated_files(directory)
    problems = differences(directory, expected)
    for path in sorted(directory.glob("*.yaml")):
        if path.name not in expected and path.read_text(encoding="utf-8").startswith(MARK):
            problems.append(f"{path.name}: no simulated profile generates it")
    return problems


def write_files(directory: Path) -> list[Path]:
    return write_texts(directory, generated_files(directory))


def main(argv: Sequence[str] | None = None) -> int:
    return generator_main(argv, prog="python -m carlatune.drivers.serve.profiles",
                          doc=__doc__, default_dir=PROFILES_DIR, stale=stale_files,
                          write=write_files)


if __name__ == "__main__":
    sys.exit(main())
