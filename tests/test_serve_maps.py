"""The shipped register maps and DBC files match the generator, for every registered plant."""

from __future__ import annotations

from pathlib import Path

import cantools
import pytest
import yaml
from carlatune.drivers.can.dbc import CanLayout
from carlatune.drivers.can.driver import MAP_KEYS
from carlatune.drivers.modbus.mapfile import parse_modbus_map
from carlatune.drivers.section import Section
from carlatune.drivers.serve import maps
from carlatune.drivers.serve.can import check_coverage as can_coverage
from carlatune.drivers.serve.modbus import check_coverage as modbus_coverage
from carlatune.drivers.serve.run import can_bus, modbus_address, shipped_maps_dir
from carlatune.drivers.serve.stepper import Stepper
from carlatune.drivers.sim.plant import builtin_plants

from carlatune.errors import UsageError
from tests.toy_plant import NAME, ToyLag
from tools import generate_profiles as gen


def test_shipped_maps_match_the_generator(root: Path) -> None:
    directory = root / "profiles" / "maps"
    machines = builtin_plants()
    assert gen.stale_maps(directory, machines) == []
    assert shipped_maps_dir().resolve() == directory.resolve()


def test_stale_and_orphan_files_are_reported(tmp_path: Path) -> None:
    gen.write_maps(tmp_path, [])
    (tmp_path / "ghost.dbc").write_text("")
    assert gen.stale_maps(tmp_path, []) == ["ghost.dbc: no registered plant generates it"]


def test_generated_maps_cover_the_plant_and_load() -> None:
    plant = ToyLag()
    files = maps.generated_files(NAME, plant)
    assert files == maps.generated_files(NAME, ToyLag())  # deterministic
    mmap = parse_modbus_map(yaml.safe_load(files[f"{NAME}.modbus.yaml"]), "generated")
    modbus_coverage(plant, mmap.registers)
    assert mmap.url == maps.DEFAULT_MODBUS_URL
    assert [(r.name, r.table, r.address, r.type) for r in mmap.registers.values()] == [
        ("u", "holding", 0, "float32"), ("gain", "holding", 2, "float32"),
        ("start", "holding", 4, "float32"), ("y", "input", 0, "float32"),
        ("done", "input", 2, "float32"), ("cost", "input", 4, "float32")]
    db = cantools.database.load_string(files[f"{NAME}.dbc"], "dbc")
    can_map = yaml.safe_load(files[f"{NAME}.can.yaml"])
    layout = CanLayout.build(db, list(can_map["commands"]), "commands")
    can_coverage(plant, layout)
    assert layout.frame_of["y"].frame_id == maps.STATUS_BASE_ID
    assert layout.frame_of["start"].name == "Command2"


def test_a_map_missing_a_plant_channel_is_refused() -> None:
    plant = ToyLag()
    data = maps.modbus_map_data(NAME, plant)
    del data["channels"]["gain"]
    with pytest.raises(UsageError, match="plant input 'gain' has no writable register"):
        modbus_coverage(plant, parse_modbus_map(data, "m").registers)


def test_stepper_catches_up_and_drops_long_stalls() -> None:
    s = Stepper(dt=0.01, scale=2.0, start=10.0, max_lag=5)
    assert s.due(10.0) == 0
    assert s.due(10.02) == 4  # 0.02 wall s x 2 = 0.04 machine s
    assert s.due(10.02) == 0
    assert s.due(11.0) == 5 and s.dropped > 0  # a stall is not replayed in a burst
    assert s.due(s.next_time()) == 1


def test_serve_listens_where_the_map_points_unless_told() -> None:
    data = maps.modbus_map_data(NAME, ToyLag())
    data["url"] = "tcp://127.0.0.1:1502"
    mmap = parse_modbus_map(data, "m")
    assert str(modbus_address(mmap, "")) == "tcp://127.0.0.1:1502"
    assert str(modbus_address(mmap, None)) == "tcp://127.0.0.1:1502"
    assert str(modbus_address(mmap, "tcp://0.0.0.0:9")) == "tcp://0.0.0.0:9"
    section = Section(maps.can_map_data(NAME, ToyLag()), "m", MAP_KEYS)
    assert str(can_bus(section, "")) == (f"udp_multicast:{maps.DEFAULT_CAN_GROUP},"
                                         f"port={maps.DEFAULT_CAN_PORT}")
    assert str(can_bus(section, "virtual:x")) == "virtual:x"


def test_the_process_plant_is_served_with_the_templates_hand_written_maps(root: Path
                                                                         ) -> None:
    from carlatune.drivers.serve.run import machine_can_files, machine_modbus_map

    from carlatune.machines import resolve_machine

    assert maps.served_stem("process") == "pid-loop"
    for name in ("pid-loop-sim", "process"):  # the templates' machine, and the bare plant
        machine = resolve_machine(name)
        plant = machine.build()
        mmap = machine_modbus_map(machine.plant, plant)
        modbus_coverage(plant, mmap.registers)
        # the map a user copies: readings are scaled integers, as on a real drive
        assert (mmap.registers["pv"].type, mmap.registers["pv"].scale) == ("int16", 0.01)
        section, db = machine_can_files(machine.plant, plant)
        layout = CanLayout.build(db, [str(k) for k in section.mapping("commands")], "commands")
        # the set-point is a command: its read-back needs no frame, the drive reports
        # the set-point it works to instead
        can_coverage(plant, layout)
        assert "sp" in layout.inputs() and "sp" not in layout.outputs()
    assert "sp_active" in resolve_machine("pid-loop-sim").build().outputs
    assert (root / "profiles" / "maps" / "pid-loop.modbus.yaml").is_file()


def test_a_missing_hand_written_map_is_reported(tmp_path: Path) -> None:
    gen.write_maps(tmp_path, ["process"])
    assert list(tmp_path.iterdir()) == []  # the generator writes none of them
    assert gen.stale_maps(tmp_path, ["process"]) == [
        "pid-loop.modbus.yaml: missing", "pid-loop.can.yaml: missing", "pid-loop.dbc: missing"]
