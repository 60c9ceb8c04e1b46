"""A mistake in a register map or CAN map is named by the map file, its line and the key in
it, as a profile's are; a key the profile overrides is named in the profile's section."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from carlatune.drivers.can.driver import CanDriver
from carlatune.drivers.modbus.driver import ModbusDriver

from carlatune.errors import ProfileError

MAPS = Path(__file__).resolve().parent.parent / "profiles" / "maps"


def _line_of(text: str, needle: str) -> int:
    return text[:text.index(needle)].count("\n") + 1


def _modbus_map(tmp: Path, edit: tuple[str, str]) -> tuple[Path, str]:
    text = (MAPS / "fopdt-pid.modbus.yaml").read_text().replace(*edit, 1)
    path = tmp / "loop.modbus.yaml"
    path.write_text(text)
    return path, text


@pytest.mark.parametrize(("edit", "needle", "expected"), [
    (("    address: 2\n", "    address: 70000\n"), "address: 70000",
     "channels.ki.address: 70000 is not in [0, 65535]"),
    (("    type: float32\n", "    type: float31\n"), "float31",
     "channels.kp.type: 'float31' is not one of"),
    (("  ki:\n    table: holding\n", "  ki:\n    table: holding\n    tabel: 1\n"), "tabel",
     "channels.ki.tabel: unknown key (did you mean 'table'?)"),
    (("url: tcp://127.0.0.1:5020", "url: udp://127.0.0.1:5020"), "url: udp",
     "url: unknown scheme in 'udp://127.0.0.1:5020'"),
    (("    address: 2\n", "    address: 0\n"), "  ki:",
     "channels.ki: 'ki' (holding 0, float32) overlaps 'kp' (holding 0, float32)"),
])
def test_a_register_map_error_names_its_file_and_line(tmp_path: Path, edit: tuple[str, str],
                                                      needle: str, expected: str) -> None:
    path, text = _modbus_map(tmp_path, edit)
    with pytest.raises(ProfileError) as err:
        ModbusDriver.from_config({"map": path.name}, base_dir=tmp_path)
    assert str(err.value).startswith(f"{path}:{_line_of(text, needle)}: {expected}"), err.value
    assert (err.value.path, err.value.line) == (str(path), _line_of(text, needle))


def _can_map(tmp: Path, edit: tuple[str, str]) -> tuple[Path, str]:
    shutil.copy(MAPS / "fopdt-pid.dbc", tmp / "fopdt-pid.dbc")
    text = (MAPS / "fopdt-pid.can.yaml").read_text().replace(*edit, 1)
    path = tmp / "loop.can.yaml"
    path.write_text(text)
    return path, text


@pytest.mark.parametrize(("edit", "needle", "expected"), [
    (("stale_after: 0.5", "stale_after: -2"), "stale_after: -2", "stale_after: -2 is not > 0"),
    (("  Command1: {}", "  Command9: {}"), "Command9",
     "commands.Command9: the database has no frame 'Command9'"),
    (("  Command2: {}", "  Command2: {period: .inf}"), "period: .inf",
     "commands.Command2.period: inf is not > 0"),
    (("dbc: fopdt-pid.dbc", "dbc: missing.dbc"), "dbc: missing", "dbc: no such file"),
    (("interface: udp_multicast", "interface: [1]"), "interface: [1]",
     "interface: expected a non-empty string, got [1]"),
])
def test_a_can_map_error_names_its_file_and_line(tmp_path: Path, edit: tuple[str, str],
                                                 needle: str, expected: str) -> None:
    path, text = _can_map(tmp_path, edit)
    with pytest.raises(ProfileError) as err:
        CanDriver.from_config({"map": path.name}, base_dir=tmp_path)
    assert str(err.value).startswith(f"{path}:{_line_of(text, needle)}: {expected}"), err.value


def test_a_key_the_profile_overrides_is_named_in_the_profile(tmp_path: Path) -> None:
    """The map's stale_after is fine; the profile's, which wins, is the one named."""
    path, _ = _can_map(tmp_path, ("", ""))
    with pytest.raises(ProfileError) as err:
        CanDriver.from_config({"map": path.name, "stale_after": 0}, base_dir=tmp_path)
    assert str(err.value) == "driver.can.stale_after: 0 is not > 0"


def test_a_map_file_in_the_run_directory_is_still_recorded_by_its_profile_key(
        tmp_path: Path) -> None:
    """Errors name the map's own keys; the files a driver refers to keep their profile key
    paths (the run directory's copies are found by them)."""
    from carlatune.drivers import referenced

    path, _ = _can_map(tmp_path, ("", ""))
    with referenced.recording() as found:
        CanDriver.from_config({"map": path.name}, base_dir=tmp_path)
    assert set(found) == {"driver.can.map", "driver.can.dbc"}
