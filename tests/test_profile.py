from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from carlatune.errors import ProfileError
from carlatune.profile import parse_profile
from carlatune.profile.schema import json_schema, markdown_reference
from tests.toys import LAG_PROFILE

SRC = Path("lag.yaml")


def parse(text: str) -> object:
    return parse_profile(text, source=SRC)


def test_toy_profile_loads_with_defaults() -> None:
    p = parse_profile(LAG_PROFILE, source=SRC)
    assert p.name == "toy-lag" and p.seed == 3
    assert p.driver_kind == "sim" and p.driver_config == {"plant": "toy-lag"}
    assert p.bounds == {"kp": (0.1, 20.0)} and p.baseline == {"kp": 1.0}
    assert p.parameters["kp"].write == "kp"
    assert p.signals["y"].read == "y"
    assert p.trial.start == "start" and p.trial.settle == 0.0
    assert p.learner.type == "carla-budget" and p.stop.trials == 20 and p.stop.verify
    assert p.reward.terms[0].weight == -1.0


@pytest.mark.parametrize(("old", "new", "message"), [
    ("  kp: {low: 0.1,", "  kp: {lwo: 0.1,", r"lag.yaml:7: parameters.kp.lwo: unknown key "
                                              r"\(did you mean 'low'\?\)"),
    ("stop:\n  trials: 20", "stop:\n  trails: 20", r":22: stop.trails: unknown key \(did you "
                                                   r"mean 'trials'\?\)"),
    ("sample_rate: 50", "sample_rate: fast", r":13: trial.sample_rate: expected a number, "
                                             "got text"),
    ("low: 0.1, high: 20.0", "low: 30.0, high: 20.0", r"parameters.kp.high: high \(20\) must "
                                                      r"be above low \(30\)"),
    ("baseline: 1.0", "baseline: 99.0", r"parameters.kp.baseline: 99 is outside"),
    ("metric: iae", "metric: itea", r"reward.terms\[0\].metric: unknown metric 'itea' \(did you "
                                   r"mean 'itae'\?\)"),
    ("signal: y, setpoint", "signal: yy, setpoint", r"unknown signal 'yy' \(did you mean "
                                                     r"'y'\?\)"),
    ("setpoint: 1.0, weight", "weight", r"metric 'iae' needs 'setpoint' or 'reference'"),
    ("seed: 3", "seed: -1", r"seed: -1 is below the minimum 0"),
    ("seed: 3", "seed: 1.5", r"seed: expected a whole number"),
    ("duration: 3.0", "duration: 0", r"trial.duration: 0 must be greater than 0"),
    ("name: toy-lag\n", "", r"missing required key 'name'"),
    ("    - {signal: done, above: 0.5}", "    - {signal: done}", r"needs 'above' or 'below'"),
    ("seed: 3", "seed: 3\nseed: 4", r"duplicate key 'seed'"),
    ("  kp: {low", "  kp {low", r"lag.yaml:\d+: not valid YAML"),
])
def test_bad_profiles_name_file_line_and_key(old: str, new: str, message: str) -> None:
    assert old in LAG_PROFILE
    with pytest.raises(ProfileError, match=message):
        parse(LAG_PROFILE.replace(old, new, 1))


def test_error_is_one_line() -> None:
    with pytest.raises(ProfileError) as info:
        parse(LAG_PROFILE.replace("sample_rate: 50", "sample_rate: [1, 2]"))
    assert "\n" not in str(info.value)


def test_two_drivers_are_refused() -> None:
    text = LAG_PROFILE.replace("    plant: toy-lag", "    plant: toy-lag\n  modbus: {}")
    with pytest.raises(ProfileError, match="exactly one driver"):
        parse(text)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=400))
def test_fuzzed_text_only_raises_profile_error(text: str) -> None:
    try:
        parse(text)
    except ProfileError as err:
        assert "\n" not in str(err)


@settings(max_examples=200, deadline=None)
@given(st.integers(min_value=0, max_value=len(LAG_PROFILE) - 1),
       st.sampled_from(["", ":", "-", " ", "{", "]", "x", "\n", "'", "1e999", "null"]))
def test_mutated_profile_loads_or_raises_profile_error(pos: int, insert: str) -> None:
    try:
        parse(LAG_PROFILE[:pos] + insert + LAG_PROFILE[pos + 1:])
    except ProfileError as err:
        assert "\n" not in str(err)


def test_shipped_json_schema_is_generated_from_the_definitions(root: Path) -> None:
    shipped = json.loads((root / "profiles" / "schema.json").read_text())
    assert shipped == json_schema(), "regenerate: python tools/generate_schema.py"


def test_docs_reference_is_generated_from_the_definitions(root: Path) -> None:
    from carlatune.metrics import markdown_table

    doc = (root / "docs" / "profiles.md").read_text()
    assert markdown_reference() in doc, "regenerate: python tools/generate_schema.py"
    assert markdown_table() in doc


def test_the_worked_example_of_the_docs_validates_against_its_plant(root: Path,
                                                                    tmp_path: Path) -> None:
    import re

    from carlatune import session

    doc = (root / "docs" / "profiles.md").read_text()
    example = re.search(r"## A worked example.*?```yaml\n(.*?)```", doc, flags=re.S)
    assert example is not None
    path = tmp_path / "worked-example.yaml"
    path.write_text(example.group(1))
    plan = session.plan(path, mode=session.DRY_RUN, trials=2)
    assert plan.profile.name == "my-loop" and set(plan.profile.parameters) == {"kp", "ki"}
