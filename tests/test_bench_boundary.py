"""Benchmark material (test functions, references, Howell's grid, the benchmarks themselves)
lives in carlatune/bench/ and nothing else in the product imports it: the source of every
module outside it is parsed and its imports read, so a new one fails here by name."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BENCH = "carlatune.bench"
#: the one way in: ``carlatune bench NAME`` reads the index of benchmarks (the package's
#: ``BENCHES``) and imports the module it names only when that benchmark runs
INDEX = {("carlatune/commands/bench.py", BENCH),
         ("carlatune/commands/bench.py", f"{BENCH}.BENCHES")}
#: source folder -> the package it installs as (setup.py)
PACKAGES = {"carlatune": "carlatune", "drivers": "carlatune.drivers",
            "profiles": "carlatune.profiles"}


def module_name(path: Path) -> str:
    """The dotted name ``path`` (relative to the repository) installs as."""
    folder, *rest = path.with_suffix("").parts
    parts = [PACKAGES[folder], *rest]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    """Every module name ``tree`` imports (``from a import b`` counts as ``a`` and
    ``a.b``: b may be a module), relative imports resolved against ``module``."""
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                package = module.split(".")
                if not is_package:
                    package.pop()
                package = package[:len(package) - (node.level - 1)]
                base = ".".join([*package, base] if base else package)
            out.add(base)
            out.update(f"{base}.{alias.name}" for alias in node.names)
    return out


def into_bench(names: set[str]) -> set[str]:
    return {n for n in names if n == BENCH or n.startswith(BENCH + ".")}


def product_modules() -> list[Path]:
    paths = [p.relative_to(ROOT) for folder in PACKAGES for p in (ROOT / folder).rglob("*.py")]
    return sorted(p for p in paths if p.parts[:2] != ("carlatune", "bench"))


def test_nothing_outside_bench_imports_benchmark_material() -> None:
    offenders = []
    for path in product_modules():
        tree = ast.parse((ROOT / path).read_text(encoding="utf-8"), filename=str(path))
        names = imported(tree, module_name(path), path.name == "__init__.py")
        offenders += [f"{path}: imports {name}" for name in sorted(into_bench(names))
                      if (path.as_posix(), name) not in INDEX]
    assert offenders == []


def test_the_scan_covers_the_product_and_sees_every_form_of_import() -> None:
    scanned = {p.as_posix() for p in product_modules()}
    assert {"carlatune/tuner.py", "drivers/sim/plant.py", "drivers/serve/run.py",
            "carlatune/commands/bench.py"} <= scanned
    assert not any(p.startswith("carlatune/bench/") for p in scanned)
    # the benchmark material has moved in, and left nothing behind
    for moved in ("testfunctions", "references", "grid_reference", "episode"):
        assert (ROOT / "carlatune" / "bench" / f"{moved}.py").is_file()
    assert not (ROOT / "carlatune" / "testfunctions.py").exists()
    assert not (ROOT / "drivers" / "sim" / "references.py").exists()
    assert not (ROOT / "carlatune" / "learners" / "grid_reference.py").exists()
    source = """
import carlatune.bench.references
from carlatune.bench.testfunctions import FIXED
from carlatune import bench
from ..bench import episode
def late():
    from carlatune.bench.grid_reference import GridCARLA
"""
    names = into_bench(imported(ast.parse(source), "carlatune.commands.x", False))
    assert names == {"carlatune.bench", "carlatune.bench.references",
                     "carlatune.bench.testfunctions", "carlatune.bench.testfunctions.FIXED",
                     "carlatune.bench.episode", "carlatune.bench.grid_reference",
                     "carlatune.bench.grid_reference.GridCARLA"}


@pytest.mark.parametrize(("path", "name"), [("drivers/sim/plant.py", "carlatune.drivers.sim.plant"),
                                            ("carlatune/bench/__init__.py", "carlatune.bench"),
                                            ("profiles/__init__.py", "carlatune.profiles")])
def test_module_names_are_the_installed_ones(path: str, name: str) -> None:
    assert module_name(Path(path)) == name
