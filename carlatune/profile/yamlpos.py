"""YAML loading that remembers the file line of every key, so errors can name it.

PyYAML's composed node tree carries a start mark per node; walking it once gives a map from
key path (``("parameters", "kp", "low")``) to line number, next to the plain data.
"""

from __future__ import annotations

from typing import Any

import yaml

Path_ = tuple[str | int, ...]


class _SafeLineLoader(yaml.SafeLoader):
    """SafeLoader (no arbitrary objects) whose duplicate keys are an error, not a silent
    overwrite: a profile that sets ``low`` twice is a mistake worth naming."""


def _lines(node: yaml.Node, path: Path_, out: dict[Path_, int]) -> None:
    out[path] = node.start_mark.line + 1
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
