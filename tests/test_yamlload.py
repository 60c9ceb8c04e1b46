"""The YAML loader's limits (carlatune/yamlload.py), in memory: what each refuses, at which
line, and that a hostile file is refused before it grows (tracemalloc, not a clock)."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import pytest
import yaml

from carlatune.errors import ProfileError
from carlatune.yamlload import MAX_DEPTH, MAX_NODES, parse_yaml, read_yaml
from tests.test_yaml_hostile import LAUGHS

PROFILES = Path(__file__).resolve().parent.parent / "profiles"


@pytest.fixture(autouse=True, params=["libyaml", "python"])
def parser(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """The loader's limits hold whichever parser PyYAML has: libyaml's or its own."""
    from carlatune import yamlload

    if request.param == "python":
        monkeypatch.setattr(yamlload, "_LOADER", yamlload._PyLoader)
    elif not yaml.__with_libyaml__:
        pytest.skip("PyYAML without libyaml")
    return str(request.param)


def _peak_of(text: str) -> tuple[str, int]:
    """The error a text gets and the peak memory traced while loading it."""
    tracemalloc.start()
    try:
        with pytest.raises(ProfileError) as err:
            parse_yaml(text, "x.yaml")
        return str(err.value), tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_billion_laughs_is_refused_before_it_is_expanded() -> None:
    message, peak = _peak_of(LAUGHS)
    assert f"more than {MAX_NODES} nodes" in message
    # 9**9 strings would be gigabytes; refused at the first alias past the bound
    assert peak < 5_000_000


@pytest.mark.parametrize("text", ["a: &a [*a]", "a: &a {b: *a}"])
def test_an_alias_inside_its_own_anchor_is_refused(text: str) -> None:
    message, _ = _peak_of(text)
    assert message == "x.yaml:1: alias *a is inside its own anchor: a recursive structure"


def test_aliases_within_the_limits_load_with_their_lines() -> None:
    doc = parse_yaml("base: &b {x: 1, y: 2}\nc:\n  <<: *b\n  y: 3\nd: [*b, *b]\n", "x.yaml")
    assert doc.data["c"] == {"x": 1, "y": 3} and doc.data["d"] == [{"x": 1, "y": 2}] * 2
    # a key written out has its own line; an aliased value, the line it is written on
    assert doc.line_of(("c", "y")) == 4 and doc.line_of(("d", 1, "x")) == 1


def test_depth_at_the_limit_loads_and_one_more_is_refused() -> None:
    def nested(n: int) -> str:
        return "[" * n + "]" * n

    parse_yaml(nested(MAX_DEPTH), "x.yaml")
    message, _ = _peak_of(nested(MAX_DEPTH + 1))
    assert message == f"x.yaml:1: nested deeper than {MAX_DEPTH} levels"


@pytest.mark.parametrize(("text", "expected"), [
    ("a: 1\nb:\n  ? [c]\n  : 2\n", "x.yaml:3: b: key a list is not a name"),
    ("a: 1\nb:\n  true: 2\n", "x.yaml:3: b: key 'true' is not a name"),
    ("a: 1\na: 2\n", "x.yaml:2: duplicate key 'a'"),
    ("a: 1\nb: 2024-13-45\n", "x.yaml:2: not valid YAML: '2024-13-45' is not a valid timestamp"),
    ("a:\n  b: " + "9" * 5000 + "\n", "x.yaml:2: not valid YAML: '999999"),
    ("a:\n  b: " + "9" * 400 + "\n", "x.yaml:2: not valid YAML: '999999"),
    ("a: 1\nb: \"\x07\"\n", "x.yaml:2: not valid YAML: character '\\x07' is not allowed in YAML"),
    ("a: !!python/object:os.system ls\n", "x.yaml:1: not valid YAML: could not determine"),
])
def test_what_does_not_construct_is_named_at_its_line(text: str, expected: str) -> None:
    message, _ = _peak_of(text)
    assert message.startswith(expected), message
    assert "\n" not in message


def test_a_key_holding_a_line_break_stays_on_one_line(tmp_path: Path) -> None:
    text = (PROFILES / "fopdt-pid.yaml").read_text().replace("trial:\n", 'trial:\n  "a\\nb": 1\n')
    path = tmp_path / "p.yaml"
    path.write_text(text)
    from carlatune.profile import load_profile

    with pytest.raises(ProfileError) as err:
        load_profile(path)
    assert "\n" not in str(err.value) and "trial.a\\nb: unknown key" in str(err.value)


def test_a_file_over_the_size_limit_is_not_read_whole(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    path.write_text("a: [" + "1," * 3_000_000 + "1]\n")
    tracemalloc.start()
    try:
        with pytest.raises(ProfileError, match="larger than the limit of 1000000 bytes"):
            read_yaml(path)
        assert tracemalloc.get_traced_memory()[1] < 3_000_000
    finally:
        tracemalloc.stop()
