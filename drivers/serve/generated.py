"""What the two file generators share: writing their files, comparing them with what is on
disk, and their command line (``--check`` exits 1 on stale files, for the tests and CI)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from carlatune.errors import UsageError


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


def generator_main(argv: Sequence[str] | None, *, prog: str, doc: str, default_dir: Path,
                   stale: Callable[[Path], list[str]],
                   write: Callable[[Path], list[Path]]) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=doc.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="only report stale files")
    parser.add_argument("--dir", type=Path, default=default_dir)
    args = parser.parse_args(argv)
    if not args.dir.is_dir():
        # a mistyped folder would otherwise find no sources and report nothing stale
        print(f"error: {args.dir}: no such folder", file=sys.stderr)
        return 2
    try:
        if args.check:
            problems = stale(args.dir)
            for line in problems:
                print(line, file=sys.stderr)
            return 1 if problems else 0
        for path in write(args.dir):
            print(path)
    except UsageError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0
