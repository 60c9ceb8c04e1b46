"""What ``carlatune serve NAME`` serves: a simulated profile's plant with its options, before a
plant of the same name; and the served maps cover every option set of a plant."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from carlatune.drivers.serve import maps
from carlatune.drivers.sim.driver import SimDriver
from carlatune.drivers.sim.linear_motor import LinearMotor
from click.testing import CliRunner

from carlatune import session
from carlatune.cli import main
from carlatune.errors import UsageError
from carlatune.machines import Machine, profile_machines, resolve_machine
from carlatune.profile import load_profile

HEAVY = """\
name: linear-motor
machine: linear-motor
driver:
  sim: {plant: linear-motor, options: {friction: 0.6}}
parameters:
  stroke: {low: 0.0, high: 1.0, baseline: 0.5}
signals:
  first_fire_time: {}
  done: {}
trial:
  duration: 4.0
  sample_rate: 25
  end_when:
    - {signal: done, above: 0.5}
reward:
  terms:
    - {metric: final, signal: first_fire_time, transform: gaussian, target: 0.3, c: 1000}
stop:
  trials: 2
"""


def test_a_builtin_profile_gives_its_plant_and_options() -> None:
    machine = resolve_machine("wire-winder-round")
    assert (machine.plant, dict(machine.options)) == ("wire-winder", {"flange": "round"})
    assert machine.profile == load_profile("wire-winder-round").source
    plant = machine.build()
    # round flanges bend; the plant's default, flat, do not
    assert getattr(plant, "bend", 0.0) == 3.0
    assert machine.label("wire-winder-round") == \
        "wire-winder-round (plant wire-winder, flange=round)"


def test_the_profile_wins_over_a_plant_of_the_same_name(tmp_path: Path) -> None:
    # the built-in linear-motor profile runs its plant with no options: the same machine
    builtin = resolve_machine("linear-motor")
    assert builtin.profile is not None and builtin.plant == "linear-motor"
    assert builtin.label("linear-motor") == "linear-motor"
    # a profile of that name that does set options is what the name means
    (tmp_path / "linear-motor.yaml").write_text(HEAVY)
    near = resolve_machine("linear-motor", near=tmp_path)
    assert dict(near.options) == {"friction": 0.6}
    assert near.build().friction == 0.6


def test_a_bare_plant_runs_with_its_defaults() -> None:
    machine = resolve_machine("toy-lag")  # registered by the tests, no profile of its name
    assert machine == Machine("toy-lag") and machine.sim_config() == {"plant": "toy-lag"}


def test_a_profile_file_is_a_machine(tmp_path: Path) -> None:
    path = tmp_path / "heavy.yaml"
    path.write_text(HEAVY)
    machine = resolve_machine(str(path))
    assert machine.sim_config() == {"plant": "linear-motor", "options": {"friction": 0.6}}
    assert machine.label(str(path)) == f"{path} (plant linear-motor, friction=0.6)"


@pytest.mark.parametrize(("name", "message"), [
    ("wire-windr-round", r"unknown machine 'wire-windr-round' \(did you mean "
                         r"'wire-winder-round'\?\)"),
    ("linear-motor-modbus.yaml", r"no such profile file"),
    ("", r"unknown machine ''"),
])
def test_what_names_no_machine_is_one_clear_error(name: str, message: str) -> None:
    with pytest.raises(UsageError, match=message):
        resolve_machine(name)


def test_a_fieldbus_profile_is_no_machine_to_serve(root: Path) -> None:
    with pytest.raises(UsageError, match=r"drives a modbus machine, not a simulated plant"):
        resolve_machine(str(root / "profiles" / "linear-motor-modbus.yaml"))
    # by name, a field-bus profile is skipped: nothing simulated is called that
    with pytest.raises(UsageError, match=r"unknown machine 'linear-motor-modbus'"):
        resolve_machine("linear-motor-modbus")


def test_serve_names_the_culprit_without_a_traceback(tmp_path: Path) -> None:
    result = CliRunner().invoke(main, ["serve", "no-such-machine", "--modbus"])
    assert result.exit_code == 2
    assert "unknown machine 'no-such-machine'" in result.output
    bad = tmp_path / "bad.yaml"
    bad.write_text(HEAVY.replace("friction: 0.6", "fiction: 0.6"))
    result = CliRunner().invoke(main, ["serve", str(bad), "--modbus"])
    assert result.exit_code == 2
    assert "plant 'linear-motor'" in result.output and "fiction" in result.output
    assert "Traceback" not in result.output


def test_a_twin_dry_runs_the_machine_its_source_profile_serves(tmp_path: Path,
                                                               root: Path) -> None:
    # the twin of an optioned profile in its own folder: its dry run uses the options
    (tmp_path / "heavy.yaml").write_text(HEAVY.replace("name: linear-motor", "name: heavy"))
    twin = yaml.safe_load(HEAVY)
    twin.update(name="heavy-modbus", machine="heavy",
                driver={"modbus": {"map": str(root / "profiles" / "maps" /
                                              "linear-motor.modbus.yaml")}})
    (tmp_path / "heavy-modbus.yaml").write_text(yaml.safe_dump(twin))
    driver = session.build_driver(load_profile(tmp_path / "heavy-modbus.yaml"),
                                  session.DRY_RUN, seed=0)
    assert isinstance(driver, SimDriver) and isinstance(driver.plant, LinearMotor)
    assert driver.plant.friction == 0.6


def test_the_maps_cover_every_option_set_of_a_plant() -> None:
    # round flanges move out by up to 3 mm: the wire winder's map lets a reading say so
    assert {dict(m.options)["flange"] for m in profile_machines("wire-winder")} == \
        {"flat", "round"}
    data = yaml.safe_load(maps.generated_files("wire-winder")["wire-winder.modbus.yaml"])
    flange = data["channels"]["left_flange"]
    assert (flange["low"], flange["high"]) == (50.0, 53.0)
    # a plant alone is mapped as it is
    only = yaml.safe_load(maps.modbus_map_text("wire-winder", resolve_machine(
        "wire-winder").build()))
    assert only["channels"]["left_flange"]["high"] == 50.0
