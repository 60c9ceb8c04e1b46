"""The field-bus profiles of the served machines: generated from the simulated ones, shipped
up to date, loadable, and dry-runnable against what their ``machine`` names (the simulated
profile they come from, its plant options included)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from carlatune.drivers.serve.maps import HAND_WRITTEN

from carlatune import session
from carlatune.profile import load_profile
from tools import generate_profiles as gen

SIM = """\
# a comment that must survive
name: {name}
description: "quoted: with a colon"
{machine}driver:
  sim: {{plant: {plant}{options}}}

parameters:
  stroke: {{low: 0.0, high: 1.0, baseline: 0.5}}   # kept too
signals:
  first_fire_time: {{}}
  done: {{}}
trial:
  duration: 4.0
  sample_rate: 25
  end_when:
    - {{signal: done, above: 0.5}}
reward:
  terms:
    - {{metric: final, signal: first_fire_time, transform: gaussian, target: 0.3, c: 1000}}
stop:
  trials: 3
"""


def sim_profile(directory: Path, stem: str, *, plant: str = "linear-motor",
                machine: str | None = "", options: str = "") -> Path:
    line = "" if machine is None else f"machine: {machine or plant}\n"
    path = directory / f"{stem}.yaml"
    path.write_text(SIM.format(name=stem, plant=plant, machine=line, options=options))
    return path


@pytest.fixture
def profiles_dir(tmp_path: Path, root: Path) -> Path:
    # generated profiles name their map relative to their folder, as the shipped ones do
    shutil.copytree(root / "profiles" / "maps", tmp_path / "maps")
    return tmp_path


def test_the_shipped_generated_files_are_the_tools_output(root: Path) -> None:
    # as a developer runs it: the script, from the checkout, on the shipped folder
    out = subprocess.run([sys.executable, "tools/generate_profiles.py", "--check"], cwd=root,
                         capture_output=True, text=True)
    assert (out.returncode, out.stderr) == (0, "")


def test_every_simulated_profile_has_its_twins(root: Path) -> None:
    directory = root / "profiles"
    made = gen.profile_files(directory)
    # every simulated profile has its two field-bus profiles, plant options or not
    sims = [p for p in directory.glob("*.yaml") if "sim" in yaml.safe_load(p.read_text())["driver"]]
    # but the process plant's: its maps are hand-written, and so are its twins, the
    # templates a user copies, which name it as their machine
    hand = {p for p in sims
            if yaml.safe_load(p.read_text())["driver"]["sim"]["plant"] in HAND_WRITTEN}
    assert hand == {directory / "pid-loop-sim.yaml"}
    for twin in ("pid-loop", "pid-loop-can"):
        assert yaml.safe_load((directory / f"{twin}.yaml").read_text())["machine"] == \
            "pid-loop-sim"
    assert {s.path for s in gen.sources(directory)} == set(sims) - hand
    for path in set(sims) - hand:
        assert {f"{path.stem}-modbus.yaml", f"{path.stem}-can.yaml"} <= set(made)
    for optioned in ("fopdt-pid", "wire-winder", "wire-winder-round"):
        assert f"{optioned}-modbus.yaml" in made and f"{optioned}-can.yaml" in made


def test_generated_profile_keeps_everything_but_the_driver(profiles_dir: Path) -> None:
    src = sim_profile(profiles_dir, "motor-time", machine=None)
    text = gen.fieldbus_text(gen.Source(src, src.read_text(), "linear-motor"), "modbus")
    data, original = yaml.safe_load(text), yaml.safe_load(src.read_text())
    assert data["driver"] == {"modbus": {"map": "maps/linear-motor.modbus.yaml"}}
    assert data["name"] == "motor-time-modbus"
    assert data["machine"] == "motor-time"  # the source profile, added when it names none
    assert data["description"] == "quoted: with a colon - over Modbus"
    for key in ("parameters", "signals", "trial", "reward", "stop"):
        assert data[key] == original[key]
    assert "# a comment that must survive" in text and "# kept too" in text
    assert text.startswith(gen.MARK)


def test_generator_writes_checks_and_reports_orphans(profiles_dir: Path) -> None:
    sim_profile(profiles_dir, "motor-a")
    sim_profile(profiles_dir, "motor-b", options=", options: {friction: 0.4}")
    assert gen.stale_profiles(profiles_dir) == ["motor-a-can.yaml: missing",
                                                "motor-a-modbus.yaml: missing",
                                                "motor-b-can.yaml: missing",
                                                "motor-b-modbus.yaml: missing"]
    assert gen.main(["--dir", str(profiles_dir)]) == 0
    # a plant with options is served under its profile's name: it gets its twins too
    assert sorted(p.name for p in profiles_dir.glob("*.yaml")) == [
        "motor-a-can.yaml", "motor-a-modbus.yaml", "motor-a.yaml",
        "motor-b-can.yaml", "motor-b-modbus.yaml", "motor-b.yaml"]
    assert gen.main(["--dir", str(profiles_dir), "--check"]) == 0
    # generated files are never sources themselves, and edits or orphans are reported
    (profiles_dir / "motor-a-can.yaml").write_text(
        (profiles_dir / "motor-a-can.yaml").read_text().replace("stroke", "strok"))
    (profiles_dir / "motor-a.yaml").rename(profiles_dir / "motor-c.yaml")
    problems = gen.stale_profiles(profiles_dir)
    assert "motor-a-can.yaml: no simulated profile generates it" in problems
    assert "motor-c-modbus.yaml: missing" in problems
    assert gen.main(["--dir", str(profiles_dir), "--check"]) == 1


@pytest.mark.parametrize("args", [[], ["--check"]])
def test_the_generator_refuses_a_missing_folder_by_name(
        tmp_path: Path, args: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "no-such"
    assert gen.main(["--dir", str(missing), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {missing}: no such folder"]
    assert not missing.exists()


def test_a_source_with_two_driver_keys_is_one_clear_error(profiles_dir: Path) -> None:
    src = sim_profile(profiles_dir, "twice")
    text = src.read_text() + "driver:\n  sim: {plant: linear-motor}\n"
    with pytest.raises(gen.UsageError, match="expected one top-level 'driver' key, found 2"):
        gen.fieldbus_text(gen.Source(src, text, "linear-motor"), "can")


@pytest.mark.parametrize("medium", ["modbus", "can"])
def test_generated_profiles_load_and_dry_run_against_the_plant(
        profiles_dir: Path, tmp_path: Path, medium: str) -> None:
    sim_profile(profiles_dir, "motor")
    gen.write_profiles(profiles_dir)
    path = profiles_dir / f"motor-{medium}.yaml"
    profile = load_profile(path)
    assert profile.driver_kind == medium and profile.machine == "motor"
    # the run's driver reads its map (nothing opened) and has every channel the profile uses
    run_plan = session.plan(path, mode=session.RUN, out=tmp_path / "never")
    assert run_plan.driver.kind == medium
    assert not run_plan.driver.is_open
    dry = session.execute(session.plan(path, mode=session.DRY_RUN, out=tmp_path / "dry"))
    plain = session.execute(session.plan(profiles_dir / "motor.yaml", mode=session.DRY_RUN,
                                         out=tmp_path / "plain"))
    assert dry.best == plain.best and dry.best_reward == plain.best_reward
