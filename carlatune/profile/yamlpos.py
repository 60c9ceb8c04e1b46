"""YAML loading that remembers the file line of every key, so errors can name it.

PyYAML's composed node tree carries a start mark per node; walking it once gives a map from
key path (``("parameters", "kp", "low")``) to line number, next to the plain data.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import yaml

Path_ = tuple[str | int, ...]


def line_of(lines: Mapping[Path_, int], path: Path_) -> int | None:
    """The line of ``path``, or of its nearest parent key that has one (a default filled in
    by the loader has no line of its own; the section it belongs to does)."""
    for n in range(len(path), -1, -1):
        if path[:n] in lines:
            return lines[path[:n]]
    return None


def key_text(path: Path_) -> str | None:
    """A key path as the user reads it: ``trial.excitation[0].write.sp``."""
    key = ".".join(str(p) if isinstance(p, str) else f"[{p}]" for p in path)
    return key.replace(".[", "[") or None


class _SafeLineLoader(yaml.SafeLoader):
    """SafeLoader (no arbitrary objects) whose duplicate keys are an error, not a silent
    overwrite: a profile that sets ``low`` twice is a mistake worth naming."""


def _lines(node: yaml.Node, path: Path_, out: dict[Path_, int]) -> None:
    # a key's own line, not its value's: a block mapping's value starts on the next line
    out.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        seen: set[str] = set()
        for key_node, value_node in node.value:
            key = str(key_node.value)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark)
            seen.add(key)
            out[(*path, key)] = key_node.start_mark.line + 1
            _lines(value_node, (*path, key), out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _lines(item, (*path, i), out)


def load_with_lines(text: str) -> tuple[Any, dict[Path_, int]]:
    """Parse YAML text; return the data and a map key path -> 1-based line number."""
    node = yaml.compose(text, Loader=_SafeLineLoader)
    lines: dict[Path_, int] = {}
    if node is None:
        return None, lines
    _lines(node, (), lines)
    data = yaml.load(text, Loader=_SafeLineLoader)
    return data, lines
