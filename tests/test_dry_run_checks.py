"""A dry run of a field-bus profile checks the profile's driver section (its register map)
as ``run`` would, though it simulates the machine: the rehearsal refuses what the run would
refuse, and its run directory keeps the map."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from carlatune.cli import main
from carlatune.profile.load import resolve

TEMPLATE = resolve("pid-loop")
MAP = TEMPLATE.parent / "maps" / "pid-loop.modbus.yaml"


def _copy(tmp_path: Path, edit: tuple[str, str] | None = None) -> Path:
    """The template profile and its map, copied as a user would, the map edited."""
    (tmp_path / "maps").mkdir(parents=True)
    text = MAP.read_text()
    if edit is not None:
        assert edit[0] in text
        text = text.replace(edit[0], edit[1])
    (tmp_path / "maps" / MAP.name).write_text(text)
    return Path(shutil.copy(TEMPLATE, tmp_path / "my-loop.yaml"))


def _dry_run(profile: Path, out: Path, *extra: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, ["dry-run", str(profile), "--trials", "2", "--quiet",
                                  "--out", str(out), *extra])
    return r.exit_code, r.stderr


@pytest.mark.parametrize("model", [(), ("--model", "fopdt:K=2,T=5,L=0.5")],
                         ids=["machine", "model"])
@pytest.mark.parametrize("edit, culprit", [
    (("  kd: {table: holding, address: 4,", "  kdd: {table: holding, address: 4,"),
     "parameters.kd.write: the machine has no input 'kd' (did you mean 'kdd'?)"),
    (("high: 10.0, unit: \"1/s\"", "high: 0.5, unit: \"1/s\""),
     "parameters.ki.high: 1 is above the limits of channel 'ki' [0, 0.5]"),
], ids=["renamed", "limits"])
def test_a_map_the_run_would_refuse_refuses_the_dry_run(
        tmp_path: Path, edit: tuple[str, str], culprit: str, model: tuple[str, ...]) -> None:
    profile = _copy(tmp_path, edit)
    code, err = _dry_run(profile, tmp_path / "run", *model)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and culprit in err, err
    assert not (tmp_path / "run").exists()
    # the same line as the check a run makes
    validate = CliRunner().invoke(main, ["profiles", "validate", str(profile)])
    assert validate.exit_code == 2 and culprit in validate.stderr


def test_identify_dry_run_checks_the_map_too(tmp_path: Path) -> None:
    profile = _copy(tmp_path, ("  kd: {table: holding, address: 4,",
                               "  kdd: {table: holding, address: 4,"))
    r = CliRunner().invoke(main, ["identify", str(profile), "--dry-run", "--out",
                                  str(tmp_path / "run")])
    assert r.exit_code == 2
    assert "parameters.kd.write: the machine has no input 'kd'" in r.stderr
    assert not (tmp_path / "run").exists()


def test_an_ownership_channel_the_map_lacks_refuses_the_dry_run(tmp_path: Path) -> None:
    # a dry run simulates without the token, but the run would write it
    profile = _copy(tmp_path)
    text = profile.read_text()
    assert "  # owner: owner " in text
    profile.write_text(text.replace("  # owner: owner ", "  owner: spare   "))
    code, err = _dry_run(profile, tmp_path / "run")
    assert code == 2
    assert "safety.owner: the machine has no input 'spare'" in err
    assert not (tmp_path / "run").exists()


def test_a_profile_that_leaves_the_address_to_the_run_rehearses(tmp_path: Path) -> None:
    # no url in the map nor the profile: `run --url` gives it, and the dry run opens nothing
    profile = _copy(tmp_path, ("url: tcp://127.0.0.1:5020\n", ""))
    code, err = _dry_run(profile, tmp_path / "run")
    assert code == 0, err
    # the channels are still checked
    profile = _copy(tmp_path / "renamed", ("url: tcp://127.0.0.1:5020\n", ""))
    text = (profile.parent / "maps" / MAP.name).read_text()
    (profile.parent / "maps" / MAP.name).write_text(text.replace("  kd: {", "  kdd: {"))
    code, err = _dry_run(profile, tmp_path / "refused")
    assert code == 2 and "parameters.kd.write: the machine has no input 'kd'" in err


def test_the_dry_runs_directory_keeps_the_map_it_checked(tmp_path: Path) -> None:
    profile = _copy(tmp_path)
    code, err = _dry_run(profile, tmp_path / "run")
    assert code == 0, err
    kept = tmp_path / "run" / "files" / "driver.modbus.map.yaml"
    assert kept.read_text() == MAP.read_text()
