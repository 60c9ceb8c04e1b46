"""Write the generated files of profiles/: the served machines' maps and field-bus profiles.

A development tool, run from a checkout (it is not installed with the package, and the
installed code never writes into its own folders)::

    python tools/generate_profiles.py            # rewrite profiles/maps/* and the twins
    python tools/generate_profiles.py --check    # exit 1, listing every stale file
    python tools/generate_profiles.py --dir DIR  # a profiles folder of another place

Register maps and DBC files (``maps/<plant>.modbus.yaml``, ``.can.yaml``, ``.dbc``) come
from each registered plant's channels, through the same builders ``carlatune serve`` uses
for a plant without shipped files (:mod:`carlatune.drivers.serve.maps`); the hand-written
files of a plant that stands for a user's drive (``HAND_WRITTEN``: the process plant and
its ``pid-loop`` templates) are left alone, but must be there.

A machine's simulated profile (``<name>.yaml`` with ``driver: {sim: ...}``) is the single
source of its parameters, signals, trial, reward and learner. Its Modbus and CAN profiles,
its twins, are the same text with the driver section replaced by the served machine's map
(``driver: {modbus: {map: maps/<plant>.modbus.yaml}}``, likewise ``can``), a name with the
medium appended, and ``machine: <name>``, the simulated profile itself: ``carlatune dry-run
<name>-modbus`` still runs against its plant with its ``options``, and ``carlatune run
<name>-modbus`` against ``carlatune serve <name>``, which serves that same plant with those
same options. The text is edited line by line rather than re-dumped, so the source's
comments survive.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from carlatune.drivers.serve.maps import HAND_WRITTEN, generated_files
from carlatune.drivers.sim.plant import builtin_plants

from carlatune.errors import UsageError

PROFILES_DIR = Path(__file__).resolve().parents[1] / "profiles"
PROG = "python tools/generate_profiles.py"

MEDIA: dict[str, str] = {"modbus": "Modbus", "can": "CAN"}
MARK = "# generated from "  # first line of every generated profile


# -- writing and comparing ------------------------------------------------------------------
def write_texts(directory: Path, files: Mapping[str, str]) -> list[Path]:
    """Write generated files (name -> text) into ``directory``; return their paths."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in files.items():
        path = directory / name
        path.write_text(text, encoding="utf-8")
        written.append(path)
    return written


def differences(directory: Path, expected: Mapping[str, str]) -> list[str]:
    """One line per expected file that is missing or not byte for byte the generator's."""
    problems = []
    for name, text in sorted(expected.items()):
        path = directory / name
        if not path.is_file():
            problems.append(f"{name}: missing")
        elif path.read_bytes() != text.encode("utf-8"):  # DBC files end lines with CRLF
            problems.append(f"{name}: differs from the generator")
    return problems


# -- register maps and DBC files --------------------------------------------------------------
def map_files(machines: Sequence[str]) -> dict[str, str]:
    """File name -> content of the generated map files of ``machines``."""
    files: dict[str, str] = {}
    for machine in machines:
        if machine not in HAND_WRITTEN:
            files.update(generated_files(machine))
    return files


def hand_written_files(plant: str) -> list[str]:
    stem = HAND_WRITTEN[plant]
    return [f"{stem}.modbus.yaml", f"{stem}.can.yaml", f"{stem}.dbc"]


def stale_maps(directory: Path, machines: Sequence[str]) -> list[str]:
    """Map files that differ from the generator, are missing, or belong to no machine (a
    hand-written machine's files must be there; their text is the author's)."""
    expected = map_files(machines)
    hand_written = [name for m in machines if m in HAND_WRITTEN for name in hand_written_files(m)]
    problems = differences(directory, expected)
    problems += [f"{name}: missing" for name in hand_written
                 if not (directory / name).is_file()]
    for path in sorted(directory.glob("*")):
        if path.suffix in (".yaml", ".dbc") and path.name not in (*expected, *hand_written):
            problems.append(f"{path.name}: no registered plant generates it")
    return problems


def write_maps(directory: Path, machines: Sequence[str]) -> list[Path]:
    return write_texts(directory, map_files(machines))


# -- field-bus profiles ------------------------------------------------------------------------
@dataclass(frozen=True)
class Source:
    """A simulated profile that field-bus profiles are generated from."""

    path: Path
    text: str
    plant: str


def header(source: Path, medium: str) -> str:
    return (f"{MARK}{source.name} by tools/generate_profiles.py, with the driver section\n"
            f"# of the machine served over {medium} (`carlatune serve`); regenerate with\n"
            f"# `{PROG}`, do not edit.\n")


def read_source(path: Path) -> Source | None:
    """The profile at ``path`` if field-bus profiles are generated from it: a simulated
    profile (its plant options included: ``serve`` takes the profile's name) of a plant
    whose maps are generated. A plant with hand-written maps (the process plant, served
    with the ``pid-loop`` maps) has hand-written field-bus profiles too: the templates."""
    text = path.read_text(encoding="utf-8")
    if text.startswith(MARK):
        return None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise UsageError(f"{path}: malformed YAML: {err}") from None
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
    data = yaml.safe_load(source.text)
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


def profile_files(directory: Path) -> dict[str, str]:
    """File name -> content of every generated profile for the sources in ``directory``."""
    out: dict[str, str] = {}
    for source in sources(directory):
        for medium in MEDIA:
            out[f"{source.path.stem}-{medium}.yaml"] = fieldbus_text(source, medium)
    return out


def stale_profiles(directory: Path) -> list[str]:
    """Generated profiles that differ from the generator, are missing, or whose source is
    gone."""
    expected = profile_files(directory)
    problems = differences(directory, expected)
    for path in sorted(directory.glob("*.yaml")):
        if path.name not in expected and path.read_text(encoding="utf-8").startswith(MARK):
            problems.append(f"{path.name}: no simulated profile generates it")
    return problems


def write_profiles(directory: Path) -> list[Path]:
    return write_texts(directory, profile_files(directory))


# -- both, from the command line ------------------------------------------------------------
def stale(directory: Path, machines: Sequence[str]) -> list[str]:
    """Every stale file of the profiles folder ``directory``, its maps/ first."""
    return [f"maps/{line}" for line in stale_maps(directory / "maps", machines)] + \
        stale_profiles(directory)


def write(directory: Path, machines: Sequence[str]) -> list[Path]:
    return write_maps(directory / "maps", machines) + write_profiles(directory)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="only report stale files")
    parser.add_argument("--dir", type=Path, default=PROFILES_DIR,
                        help="the profiles folder (its maps in DIR/maps)")
    args = parser.parse_args(argv)
    if not args.dir.is_dir():
        # a mistyped folder would otherwise find no sources and report nothing stale
        print(f"error: {args.dir}: no such folder", file=sys.stderr)
        return 2
    machines = builtin_plants()
    try:
        if args.check:
            problems = stale(args.dir, machines)
            for line in problems:
                print(line, file=sys.stderr)
            return 1 if problems else 0
        for path in write(args.dir, machines):
            print(path)
    except UsageError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
