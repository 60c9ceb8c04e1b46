"""The built-in profiles and a register map, mutated as text and as data: ``profiles
validate`` ends with ok or one error line (exit 0 or 2), never an internal error or a
traceback, and loading stays within a memory bound (counted by tracemalloc, not timed)."""

from __future__ import annotations

import math
import shutil
import tempfile
import tracemalloc
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from carlatune.cli import main
from carlatune.profile import builtin_names

ROOT = Path(__file__).resolve().parent.parent
PROFILES = ROOT / "profiles"
NAMES = builtin_names()
MAP = "fopdt-pid.modbus.yaml"
MEMORY_BOUND = 64_000_000  # bytes traced while one mutated file is validated

FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

#: what YAML gives meaning to, and what the loader and schema bound
TOKENS = ["[", "]", "{", "}", ": ", "- ", "\n", "\n  ", "\t", "&a ", "*a", "<<: *a", "!!set ",
          "!!binary ", "!!python/object:os.system ", "? ", "---\n", "'", '"', "#", "|\n",
          ".inf", "-.inf", ".nan", "1e400", "9" * 400, "0x7fffffffffffffffff", "2024-13-45",
          "~", "null", "true", "5: ", "\x00", "\x85", "\u2028", "\ufeff", "é", "%YAML 1.1\n",
          "[" * 200, "{a: " * 50, "-1", "0", "1.0e+300"]


@pytest.fixture(scope="module")
def workdir() -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        shutil.copytree(PROFILES / "maps", root / "maps")
        yield root


def _validate(path: Path) -> None:
    """``profiles validate PATH`` in this process: exit 0 or 2, one line, no traceback."""
    tracemalloc.start()
    try:
        result = CliRunner().invoke(main, ["profiles", "validate", str(path)])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    out = result.output
    assert result.exit_code in (0, 2), out
    assert "internal error" not in out and "Traceback" not in out, out
    if result.exit_code == 2:
        errors = [line for line in out.splitlines() if line.startswith("carlatune: error: ")]
        assert len(errors) == 1, out
    assert peak < MEMORY_BOUND, f"{peak} bytes traced"


@st.composite
def text_mutation(draw: st.DrawFn, text: str) -> str:
    """``text`` with a few edits: YAML tokens inserted, a slice deleted or repeated, a line
    swapped with another."""
    for _ in range(draw(st.integers(1, 4))):
        n = len(text)
        at = draw(st.integers(0, n))
        kind = draw(st.sampled_from(["insert", "delete", "repeat", "swap", "replace"]))
        if kind == "insert":
            token = draw(st.sampled_from(TOKENS) | st.text(max_size=8))
            text = text[:at] + token + text[at:]
        elif kind == "delete":
            text = text[:at] + text[at + draw(st.integers(1, 40)):]
        elif kind == "repeat":
            piece = text[at:at + draw(st.integers(1, 200))]
            text = text[:at] + piece * draw(st.integers(2, 50)) + text[at:]
        elif kind == "swap":
            lines = text.splitlines(keepends=True)
            if len(lines) > 1:
                i, j = (draw(st.integers(0, len(lines) - 1)) for _ in range(2))
                lines[i], lines[j] = lines[j], lines[i]
                text = "".join(lines)
        else:
            # a number's digits for something else
            digits = [i for i, c in enumerate(text) if c.isdigit()]
            if digits:
                i = draw(st.sampled_from(digits))
                text = text[:i] + draw(st.sampled_from(TOKENS)) + text[i + 1:]
    return text


#: values a key may be given instead of its own: every YAML type, the bounds' edges
VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**20), 10**20)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20)
    | st.sampled_from([0, -1, 1e12, 1e13, 86400.0, 86401.0, 1e-300, "start", "pv", ""]),
    lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(st.text(max_size=6) | st.integers(0, 9), inner, max_size=4),
    max_leaves=12)


def _paths(data: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [path]
    if isinstance(data, dict):
        for k, v in data.items():
            out.extend(_paths(v, (*path, k)))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out.extend(_paths(v, (*path, i)))
    return out


@st.composite
def data_mutation(draw: st.DrawFn, text: str) -> str:
    """``text`` loaded, a few of its values replaced, keys deleted or added, dumped again."""
    data = yaml.safe_load(text)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(data) if p]
        path = draw(st.sampled_from(paths))
        parent = data
        for part in path[:-1]:
            parent = parent[part]
        kind = draw(st.sampled_from(["replace", "delete", "add"]))
        if kind == "replace":
            parent[path[-1]] = draw(VALUES)
        elif kind == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.text(max_size=6) | st.integers(0, 9))] = draw(VALUES)
        else:
            parent.append(draw(VALUES))
    dumped: str = yaml.safe_dump(data, sort_keys=False, allow_unicode=True)
    return dumped


def _write(workdir: Path, name: str, text: str) -> Path:
    path = workdir / name
    # a text mutation may hold lone surrogates: written as the bytes they stand for
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    return path


@FUZZ
@given(data=st.data())
def test_a_profile_mutated_as_text_validates_or_is_one_error(workdir: Path,
                                                            data: st.DataObject) -> None:
    name = data.draw(st.sampled_from(NAMES))
    text = data.draw(text_mutation((PROFILES / f"{name}.yaml").read_text()))
    _validate(_write(workdir, "p.yaml", text))


@FUZZ
@given(data=st.data())
def test_a_profile_mutated_as_data_validates_or_is_one_error(workdir: Path,
                                                            data: st.DataObject) -> None:
    name = data.draw(st.sampled_from(NAMES))
    text = data.draw(data_mutation((PROFILES / f"{name}.yaml").read_text()))
    _validate(_write(workdir, "p.yaml", text))


@FUZZ
@given(data=st.data())
def test_a_register_map_mutated_validates_or_is_one_error(workdir: Path,
                                                         data: st.DataObject) -> None:
    """The map of fopdt-pid-modbus, mutated as text or data, under the profile unchanged."""
    original = (PROFILES / "maps" / MAP).read_text()
    mutation = data.draw(st.sampled_from([text_mutation, data_mutation]))
    (workdir / "maps" / MAP).write_bytes(
        data.draw(mutation(original)).encode("utf-8", "surrogatepass"))
    try:
        _validate(_write(workdir, "fb.yaml", (PROFILES / "fopdt-pid-modbus.yaml").read_text()))
    finally:
        (workdir / "maps" / MAP).write_text(original)


def test_validate_tells_a_good_profile_from_a_bad_one(workdir: Path) -> None:
    """The fuzzers' check is not vacuous: the same call passes a built-in profile (exit 0)
    and refuses it with an infinite duration (exit 2)."""
    text = (PROFILES / "fopdt-pid.yaml").read_text()
    bad = text.replace("  duration: 125.0", "  duration: .inf")
    assert not math.isfinite(yaml.safe_load(bad)["trial"]["duration"])
    runner = CliRunner()
    good = runner.invoke(main, ["profiles", "validate", str(_write(workdir, "a.yaml", text))])
    refused = runner.invoke(main, ["profiles", "validate", str(_write(workdir, "b.yaml", bad))])
    assert (good.exit_code, refused.exit_code) == (0, 2)
    assert "trial.duration: must be a finite number, not inf" in refused.output
