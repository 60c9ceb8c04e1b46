"""Every YAML file carlatune reads, loaded one way: safe, bounded, and with a line per key.

Profiles, register maps, CAN maps, process-model files and gains files all come through
:func:`read_yaml` (a file) or :func:`parse_yaml` (text already read). Loading is PyYAML's
safe loading (no arbitrary objects) with limits checked while the document is composed,
before anything grows with it, so a hostile file is refused in a fraction of a second and a
few megabytes of memory (docs/profiles.md, "Limits of a YAML file"):

- the file's size (:data:`MAX_BYTES`) and that it is UTF-8 text;
- nesting depth (:data:`MAX_DEPTH`): the composer and everything that walks the data
  after it recurse, and a deeper file would end in Python's RecursionError;
- nodes with every alias expanded (:data:`MAX_NODES`), and the text of scalars with every
  alias expanded (:data:`MAX_EXPANDED_TEXT`): an alias costs what its anchor holds, so the
  "billion laughs" (nine aliases of nine aliases of ...) is refused at the first alias
  past the bound, never expanded; an alias of the node it is inside (a recursive
  structure) is refused too;
- every mapping key is text (a name): ``5:`` or ``? [a]`` is an error naming its line, not
  a TypeError later; duplicate keys are an error, not a silent overwrite;
- a scalar that does not construct (an integer of thousands of digits, ``2024-13-45``) is
  an error naming its line.

Every problem is one :class:`~carlatune.errors.ProfileError` (exit 2) naming the file and,
where there is one, the line. The composed node tree gives the line of every key path
(``("parameters", "kp", "low")``), which :class:`YamlDoc` keeps beside the data.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from yaml.composer import Composer
from yaml.constructor import ConstructorError, SafeConstructor
from yaml.events import AliasEvent, ScalarEvent
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode
from yaml.parser import Parser
from yaml.reader import Reader
from yaml.resolver import Resolver
from yaml.scanner import Scanner

from carlatune.errors import ProfileError

#: the largest file read: the built-in profiles and maps are under 6 kB
MAX_BYTES = 1_000_000
#: the deepest nesting of mappings and lists: a profile nests 6 levels
MAX_DEPTH = 32
#: nodes (scalars, lists, mappings) with every alias expanded: a built-in map has ~600
MAX_NODES = 10_000
#: characters of scalar text with every alias expanded (without aliases, under MAX_BYTES)
MAX_EXPANDED_TEXT = 2 * MAX_BYTES

Path_ = tuple[str | int, ...]

_STR = "tag:yaml.org,2002:str"
_MERGE = "tag:yaml.org,2002:merge"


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


def shown(value: Any, width: int = 40) -> str:
    """``repr`` of a value from a file, cut short: an error line quotes it, not a page."""
    text = repr(value)
    return text if len(text) <= width else text[:width - 3] + "..."


@dataclass(frozen=True)
class YamlDoc:
    """A loaded file: its data, the line of every key path, and the name errors give it."""

    data: Any
    lines: Mapping[Path_, int] = field(default_factory=dict)
    source: str = ""
    #: the exact text loaded (a run directory keeps it; a hash is taken of it)
    text: str = ""

    def line_of(self, path: Path_) -> int | None:
        return line_of(self.lines, path)

    def error(self, path: Path_, message: str) -> ProfileError:
        """``file:line: key.path: message``, the line of ``path`` or of its nearest parent."""
        return ProfileError(message, path=self.source, line=self.line_of(path),
                            key=key_text(path))


class LimitError(yaml.MarkedYAMLError):
    """A file past one of the loading limits; marked at the node that crossed it."""


def _limit(problem: str, mark: Any) -> LimitError:
    return LimitError(problem=problem, problem_mark=mark)


class _BoundedComposer(Composer):
    """PyYAML's composer, counting depth, nodes and text as it goes (aliases expanded)."""

    peek_event: Callable[[], Any]  # the parser's, next in the loader's bases

    def __init__(self) -> None:
        super().__init__()
        self._depth = 0
        self._nodes = 0
        self._text = 0
        #: anchor -> (nodes, text) of what it holds, once composed
        self._held: dict[str, tuple[int, int]] = {}

    def _count(self, nodes: int, text: int, mark: Any) -> None:
        self._nodes += nodes
        self._text += text
        if self._nodes > MAX_NODES:
            raise _limit(f"more than {MAX_NODES} nodes (lists, mappings and "
                             "values, aliases expanded): not a profile or map", mark)
        if self._text > MAX_EXPANDED_TEXT:
            raise _limit(f"more than {MAX_EXPANDED_TEXT} characters of "
                             "values with aliases expanded", mark)

    def compose_node(self, parent: Node | None, index: Any) -> Node | None:
        event = self.peek_event()
        if isinstance(event, AliasEvent):
            held = self._held.get(event.anchor) if event.anchor is not None else None
            if held is None and event.anchor in self.anchors:
                raise _limit(f"alias *{event.anchor} is inside its own "
                                 "anchor: a recursive structure", event.start_mark)
            if held is not None:
                self._count(*held, event.start_mark)
            return super().compose_node(parent, index)
        if self._depth >= MAX_DEPTH:
            raise _limit(f"nested deeper than {MAX_DEPTH} levels",
                             event.start_mark)
        before = (self._nodes, self._text)
        self._count(1, len(event.value) if isinstance(event, ScalarEvent) else 0,
                    event.start_mark)
        self._depth += 1
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        anchor = getattr(event, "anchor", None)
        if anchor is not None:
            self._held[anchor] = (self._nodes - before[0], self._text - before[1])
        return node


class _Constructor(SafeConstructor):
    """SafeConstructor whose failures on a value are marked errors, not bare ValueErrors."""

    def construct_object(self, node: Node, deep: bool = False) -> Any:
        try:
            value = super().construct_object(node, deep)
            if isinstance(value, int):
                float(value)  # an integer beyond any float is no quantity of a machine
        except (ValueError, OverflowError) as err:
            raise ConstructorError(None, None, f"{shown(node.value)} is not a valid "
                                   f"{node.tag.rsplit(':', 1)[-1]}: {err}",
                                   node.start_mark) from None
        return value

class _PyLoader(Reader, Scanner, Parser, _BoundedComposer, _Constructor, Resolver):
    """PyYAML's own scanner and parser (where PyYAML is built without libyaml)."""

    def __init__(self, text: str) -> None:
        Reader.__init__(self, text)
        Scanner.__init__(self)
        Parser.__init__(self)
        _BoundedComposer.__init__(self)
        _Constructor.__init__(self)
        Resolver.__init__(self)


_LOADER: type[_PyLoader] | type[_CLoader] = _PyLoader
if yaml.__with_libyaml__:
    from yaml._yaml import CParser

    class _CLoader(_BoundedComposer, CParser, _Constructor, Resolver):
        """libyaml scans and parses (a long file in milliseconds, no recursion); the events
        are composed here, where the limits are counted."""

        def __init__(self, text: str) -> None:
            CParser.__init__(self, text)
            _BoundedComposer.__init__(self)
            _Constructor.__init__(self)
            Resolver.__init__(self)

    _LOADER = _CLoader


def _lines(node: Node, path: Path_, out: dict[Path_, int], source: str) -> None:
    out.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, MappingNode):
        seen: set[str] = set()
        for key_node, value_node in node.value:
            line = key_node.start_mark.line + 1
            if key_node.tag == _MERGE:
                # a merge's keys sit at this path; keys written out here win (setdefault)
                merged = value_node.value if isinstance(value_node, SequenceNode) else [
                    value_node]
                for m in merged:
                    _lines(m, path, out, source)
                continue
            if not isinstance(key_node, ScalarNode) or key_node.tag != _STR:
                what = ("a list" if isinstance(key_node, SequenceNode) else "a mapping"
                        if isinstance(key_node, MappingNode) else shown(key_node.value)
                        if key_node.value else "empty")
                raise ProfileError(f"key {what} is not a name: keys must be text (quote it)",
                                   path=source, line=line, key=key_text(path))
            key = key_node.value
            if key in seen:
                raise ProfileError(f"duplicate key {shown(key)}", path=source, line=line,
                                   key=key_text(path))
            seen.add(key)
            out[(*path, key)] = line
            _lines(value_node, (*path, key), out, source)
    elif isinstance(node, SequenceNode):
        for i, item in enumerate(node.value):
            _lines(item, (*path, i), out, source)


def _marked(err: yaml.YAMLError, source: str, text: str) -> ProfileError:
    """One line for a YAML error: the problem, at the line PyYAML marked."""
    mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
    line = mark.line + 1 if mark is not None else None
    problem = getattr(err, "problem", None)
    if isinstance(err, yaml.reader.ReaderError):
        # a character YAML does not allow (a control character): its position, no mark
        line = text.encode("utf-8", "surrogatepass")[:max(err.position, 0)].count(b"\n") + 1
        character = (chr(err.character) if isinstance(err.character, int)
                     else str(err.character))
        problem = f"character {character!r} is not allowed in YAML"
    if not problem:
        problem = (str(err).splitlines() or [type(err).__name__])[0]
    if problem == "exceeded maximum nesting depth":  # libyaml's own bound, far above ours
        problem, err = f"nested deeper than {MAX_DEPTH} levels", LimitError()
    prefix = "" if isinstance(err, LimitError) else "not valid YAML: "
    return ProfileError(f"{prefix}{problem}", path=source, line=line)


def parse_yaml(text: str, source: str | Path) -> YamlDoc:
    """Load YAML ``text``; ``source`` names it in errors (a file, ``generated map of x``)."""
    name = str(source)
    size = len(text.encode("utf-8", "surrogatepass"))
    if size > MAX_BYTES:
        raise ProfileError(f"{size} bytes: larger than the limit of {MAX_BYTES} bytes for a "
                           "YAML file", path=name)
    loader = None
    try:
        loader = _LOADER(text)
        node = loader.get_single_node()
        lines: dict[Path_, int] = {}
        if node is None:
            return YamlDoc(None, lines, name, text)
        _lines(node, (), lines, name)
        data = loader.construct_document(node)
    except yaml.YAMLError as err:
        raise _marked(err, name, text) from None
    finally:
        if loader is not None:
            loader.dispose()
    return YamlDoc(data, lines, name, text)


def read_text(path: Path, what: str = "file") -> str:
    """A YAML file's text: at most :data:`MAX_BYTES`, UTF-8, or one error naming the file."""
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_BYTES + 1)
    except OSError as err:
        raise ProfileError(f"cannot read the {what}: {err.strerror or err}",
                           path=str(path)) from None
    if len(raw) > MAX_BYTES:
        raise ProfileError(f"larger than the limit of {MAX_BYTES} bytes for a YAML file",
                           path=str(path))
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw.count(b"\n", 0, err.start) + 1
        raise ProfileError(f"the {what} is not UTF-8 text (byte 0x{raw[err.start]:02x} at "
                           f"offset {err.start})", path=str(path), line=line) from None


def read_yaml(path: Path, what: str = "file") -> YamlDoc:
    """Read and load the YAML file at ``path``; ``what`` names it in a read error."""
    return parse_yaml(read_text(path, what), path)
