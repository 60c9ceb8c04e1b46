"""The import graph of carlatune/ and drivers/, built from the source: no cycles between
modules or between packages, and the drivers below the core.

Every import counts, those inside functions too (a lazy import is still a dependency: it
only moves the moment it is paid for); only the names a module imports for its type hints
(under ``if TYPE_CHECKING:``) do not, since no run imports them. Packages are compared by
their first level under ``carlatune`` (``carlatune.session``, ``carlatune.learners``) and under
``carlatune.drivers`` (``carlatune.drivers.modbus``)."""

from __future__ import annotations

import ast
from collections import defaultdict
from collections.abc import Iterable, Mapping
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCES = {"carlatune": ROOT / "carlatune", "carlatune.drivers": ROOT / "drivers"}

#: what a driver (anything under drivers/ but the server) may import from the core
DRIVER_FOUNDATION = {"carlatune.errors", "carlatune.names", "carlatune.derived",
                     "carlatune.yamlload"}
#: ``carlatune serve`` is an application over the core: it loads profiles to know what to serve
APPLICATIONS = {"carlatune.drivers.serve"}


def modules() -> dict[str, Path]:
    found: dict[str, Path] = {}
    for package, folder in SOURCES.items():
        for path in folder.rglob("*.py"):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join([package, *parts])] = path
    return found


def imports(known: Mapping[str, Path]) -> dict[str, set[str]]:
    """module -> the project's modules it imports (``from a.b import c`` counts ``a.b.c``
    where that is a module, else ``a.b``)."""

    def owner(name: str) -> str | None:
        while name and name not in known:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = defaultdict(set)
    for module, path in known.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        skipped = _type_only(tree)
        for node in ast.walk(tree):
            if id(node) in skipped:
                continue
            names: list[str] = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            for name in names:
                target = owner(name) if name.startswith("carlatune") else None
                if target is not None and target != module:
                    graph[module].add(target)
    return graph


def _type_only(tree: ast.Module) -> set[int]:
    """The nodes under ``if TYPE_CHECKING:``: names for the type checker, imported by no run."""
    found: set[int] = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.If):
            continue
        test = node.test
        if (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
                isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"):
            for child in node.body:
                found.update(id(n) for n in ast.walk(child))
    return found


def package(module: str) -> str:
    parts = module.split(".")
    depth = 3 if module.startswith("carlatune.drivers.") else 2
    return ".".join(parts[:depth])


def cycles(graph: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan, iteratively)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(graph.get(root, ())))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, edges = work[-1]
            for nxt in edges:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(graph.get(nxt, ()))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        top = stack.pop()
                        on_stack.discard(top)
                        component.append(top)
                        if top == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return found


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_module_imports_itself_round_a_cycle() -> None:
    assert cycles(imports(modules())) == []


def test_no_package_imports_itself_round_a_cycle() -> None:
    by_package: dict[str, set[str]] = defaultdict(set)
    for module, targets in imports(modules()).items():
        by_package[package(module)].update(package(t) for t in targets
                                           if package(t) != package(module))
    assert cycles(by_package) == []


def test_drivers_import_only_the_foundation_of_the_core() -> None:
    wrong = sorted(
        f"{module} imports {target}"
        for module, targets in imports(modules()).items()
        if module.startswith("carlatune.drivers") and package(module) not in APPLICATIONS
        for target in targets
        if not target.startswith("carlatune.drivers") and target not in DRIVER_FOUNDATION)
    assert wrong == []
