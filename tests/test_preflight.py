"""The preflight: what a profile asks of a machine, refused before anything is opened or
written, one line naming the profile's file, line and key and both ranges.

One tank, described twice (a Modbus register map and a CAN DBC file, the same channels
and limits), and one profile for each; every case changes one value of the good profile.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from pathlib import Path

import pytest
from carlatune.drivers.serve.modbus import WRITE_CODES
from click.testing import CliRunner
from pymodbus.constants import ExcCodes

from carlatune.cli import main
from carlatune.derived import DERIVATIONS
from carlatune.preflight import SAMPLED_CORNERS, corners
from tests.toy_plant import ServedModbus, free_port, toy_profile
from tests.toys import LAG_PROFILE

TANK_MAP = """\
url: tcp://127.0.0.1:1502
channels:
  kp:    {table: holding, address: 0, type: float32, low: 0.0, high: 1.0}
  ki:    {table: holding, address: 2, type: float32, low: 0.0, high: 1.0}
  sp:    {table: holding, address: 4, type: float32, low: 30.0, high: 70.0, unit: "%"}
  ff:    {table: holding, address: 6, type: float32, low: 0.0, high: 2.0}
  start: {table: coil, address: 0, type: bool}
  reset: {table: coil, address: 1, type: bool}
  level: {table: input, address: 0, type: float32, low: 0.0, high: 100.0, unit: "%"}
  done:  {table: discrete, address: 0, type: bool}
"""

TANK_DBC = """\
VERSION ""

NS_ :

BS_:

BU_: Tuner Tank

BO_ 256 Command1: 8 Tuner
 SG_ kp : 0|32@1+ (1,0) [0|1] "" Vector__XXX
 SG_ ki : 32|32@1+ (1,0) [0|1] "" Vector__XXX

BO_ 257 Command2: 8 Tuner
 SG_ sp : 0|32@1+ (1,0) [30|70] "%" Vector__XXX
 SG_ ff : 32|32@1+ (1,0) [0|2] "" Vector__XXX

BO_ 258 Command3: 2 Tuner
 SG_ start : 0|8@1+ (1,0) [0|1] "" Vector__XXX
 SG_ reset : 8|8@1+ (1,0) [0|1] "" Vector__XXX

BO_ 512 Status1: 8 Tank
 SG_ level : 0|32@1+ (1,0) [0|100] "%" Vector__XXX
 SG_ done : 32|8@1+ (1,0) [0|1] "" Vector__XXX

SIG_VALTYPE_ 256 kp : 1;
SIG_VALTYPE_ 256 ki : 1;
SIG_VALTYPE_ 257 sp : 1;
SIG_VALTYPE_ 257 ff : 1;
SIG_VALTYPE_ 512 level : 1;
"""

DRIVERS = {
    "modbus": ("  modbus:\n    map: tank.modbus.yaml\n", "driver.modbus.map tank.modbus.yaml"),
    "can": ("  can:\n    interface: virtual\n    channel: tank\n    dbc: tank.dbc\n"
            "    commands: {Command1: {}, Command2: {}, Command3: {}}\n",
            "driver.can.dbc tank.dbc"),
}

TANK_PROFILE = """\
name: tank
description: level loop of a tank, with a feed-forward derived from the gains
driver:
{driver}parameters:
  kp:
    low: 0.0
    high: 1.0
    baseline: 0.5
  ki:
    low: 0.0
    high: 1.0
    baseline: 0.1
derived:
  feedforward:
    using: test-feedforward
    options: {{scale: 1.0}}
    writes: {{ff: ff}}
signals:
  level: {{low: 0.0, high: 95.0}}
  done: {{}}
trial:
  duration: 5.0
  sample_rate: 10
  excitation:
    - at: 1.0
      write: {{sp: 60.0}}
  end_when:
    - {{signal: done, above: 0.5}}
reward:
  terms:
    - {{metric: iae, signal: level, setpoint: 60.0, weight: -1.0}}
safety:
  abort_writes: {{reset: 1.0}}
  restore: {{sp: 50.0, reset: 0.0}}
"""


def feedforward(parameters: Mapping[str, float], options: Mapping[str, float]
                ) -> dict[str, float]:
    """The derivation ``test-feedforward``: ``ff = scale (kp + ki)``; ``fail_above`` makes
    it raise above that ``kp``, ``inf_at_zero`` makes it infinite at ``ki = 0``."""
    kp, ki = parameters["kp"], parameters["ki"]
    if kp > options.get("fail_above", math.inf):
        raise ValueError(f"no model for kp = {kp:g}")
    if options.get("inf_at_zero") and ki == 0:
        return {"ff": math.inf}
    return {"ff": options.get("scale", 1.0) * (kp + ki)}


@pytest.fixture(autouse=True)
def _derivation(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(DERIVATIONS, "test-feedforward", "tests.test_preflight:feedforward")


def tank(directory: Path, bus: str, old: str = "", new: str = "") -> Path:
    """The tank's profile for ``bus`` in ``directory``, with ``old`` replaced by ``new``."""
    (directory / "tank.modbus.yaml").write_text(TANK_MAP)
    (directory / "tank.dbc").write_text(TANK_DBC)
    text = TANK_PROFILE.format(driver=DRIVERS[bus][0])
    if old:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = directory / "tank.yaml"
    path.write_text(text)
    return path


def line_with(path: Path, snippet: str) -> int:
    """The 1-based line of ``path`` holding ``snippet`` (found once)."""
    found = [i for i, line in enumerate(path.read_text().splitlines(), 1) if snippet in line]
    assert len(found) == 1, (snippet, found)
    return found[0]


def invoke(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.stdout, r.stderr


BUSES = sorted(DRIVERS)

# (old, new, the line's snippet, key, message after the key with {source} for the limits')
CASES = {
    "parameter bound": (
        "    high: 1.0\n    baseline: 0.5", "    high: 5.0\n    baseline: 0.5", "high: 5.0",
        "parameters.kp.high",
        "5 is above the limits of channel 'kp' [0, 1] ({source}); the parameter ranges "
        "over [0, 5]"),
    "parameter low bound": (
        "    low: 0.0\n    high: 1.0\n    baseline: 0.1", "    low: -0.5\n    high: 1.0\n"
        "    baseline: 0.1", "low: -0.5", "parameters.ki.low",
        "-0.5 is below the limits of channel 'ki' [0, 1] ({source}); the parameter ranges "
        "over [-0.5, 1]"),
    "excitation": (
        "{sp: 60.0}", "{sp: 80.0}", "sp: 80.0", "trial.excitation[0].write.sp",
        "80 is above the limits of channel 'sp' [30, 70] ({source})"),
    "abort writes": (
        "{reset: 1.0}", "{reset: 2.0}", "reset: 2.0", "safety.abort_writes.reset",
        "2 is above the limits of channel 'reset' [0, 1] ({source})"),
    "derived output at a corner": (
        "{scale: 1.0}", "{scale: 1.5}", "writes: {ff: ff}", "derived.feedforward.writes.ff",
        "output 'ff' of derivation 'test-feedforward' at the corner kp=1, ki=1: 3 is above "
        "the limits of channel 'ff' [0, 2] ({source}); the parameters range over "
        "kp [0, 1], ki [0, 1]"),
    "derived output at the baseline": (
        "{scale: 1.0}", "{scale: 4.0}", "writes: {ff: ff}", "derived.feedforward.writes.ff",
        "output 'ff' of derivation 'test-feedforward' at the baseline kp=0.5, ki=0.1: 2.4 is "
        "above the limits of channel 'ff' [0, 2] ({source})"),
    "derivation raises at a corner": (
        "{scale: 1.0}", "{fail_above: 0.8}", "feedforward:", "derived.feedforward",
        "derivation 'test-feedforward' fails at the corner kp=1, ki=0: ValueError: no model "
        "for kp = 1"),
    "derivation not finite at a corner": (
        "{scale: 1.0}", "{inf_at_zero: 1}", "writes: {ff: ff}", "derived.feedforward.writes.ff",
        "derivation 'test-feedforward' gives inf for 'ff' at the corner kp=0, ki=0: not a "
        "finite number"),
    "derivation without the output": (
        "writes: {ff: ff}", "writes: {feed: ff}", "writes: {feed: ff}",
        "derived.feedforward.writes.feed",
        "derivation 'test-feedforward' gives no output 'feed' at the baseline kp=0.5, ki=0.1 "
        "(it gives: ff)"),
    "unknown derivation": (
        "using: test-feedforward", "using: test-feedfoward", "using: test-feedfoward",
        "derived.feedforward.using", "unknown derivation 'test-feedfoward' (did you mean "
        "'test-feedforward'?)"),
    "unknown input": (
        "{sp: 60.0}", "{spp: 60.0}", "spp: 60.0", "trial.excitation[0].write.spp",
        "the machine has no input 'spp' (did you mean 'sp'?)"),
    "an output written": (
        "{sp: 60.0}", "{level: 60.0}", "level: 60.0", "trial.excitation[0].write.level",
        "channel 'level' of the machine is read-only"),
    "unknown output": (
        "  done: {}", "  done: {read: dnoe}", "dnoe", "signals.done.read",
        "the machine has no output 'dnoe' (did you mean 'done'?)"),
    "a value to put back outside its limits": (
        "restore: {sp: 50.0,", "restore: {sp: 20.0,", "restore: {sp: 20.0",
        "safety.restore.sp", "20 is below the limits of channel 'sp' [30, 70] ({source})"),
    "a value to put back on a channel never written": (
        "reset: 0.0}", "reset: 0.0, kd: 1.0}", "kd: 1.0", "safety.restore.kd",
        "the run never writes 'kd': nothing to put back"),
}


def test_a_channel_the_bus_cannot_read_needs_a_value_to_put_back(tmp_path: Path) -> None:
    """A CAN command frame has no read-back: the set-point's value before the run is
    unknown, so the profile must say what to put back; a Modbus register is read."""
    for bus in BUSES:
        path = tank(tmp_path, bus, "  restore: {sp: 50.0, reset: 0.0}\n", "")
        code, _, err = invoke("profiles", "validate", str(path))
        if bus == "modbus":
            assert code == 0, err
            continue
        assert code == 2
        assert err.startswith(f"carlatune: error: {path}:{line_with(path, 'sp: 60.0')}: "
                              "trial.excitation[0].write.sp: channel 'sp' cannot be read back "
                              "from the machine (can)"), err
        assert "give it as safety.restore.sp" in err


@pytest.mark.parametrize("bus", BUSES)
def test_the_good_profile_validates(bus: str, tmp_path: Path) -> None:
    path = tank(tmp_path, bus)
    code, out, err = invoke("profiles", "validate", str(path))
    assert code == 0, err
    assert out == f"{path}: ok (tank: 2 parameter(s), driver {bus})\n"


@pytest.mark.parametrize("bus", BUSES)
@pytest.mark.parametrize("case", sorted(CASES))
def test_validate_refuses_with_the_line_key_and_both_ranges(bus: str, case: str,
                                                            tmp_path: Path) -> None:
    old, new, snippet, key, message = CASES[case]
    path = tank(tmp_path, bus, old, new)
    code, out, err = invoke("profiles", "validate", str(path))
    assert code == 2 and "ok" not in out
    where = f"carlatune: error: {path}:{line_with(path, snippet)}: {key}: "
    assert err.startswith(where + message.format(source=DRIVERS[bus][1])), err
    assert err.count("\n") == 1


def test_dry_run_refuses_a_bound_wider_than_the_simulated_plant(lag_profile: Path,
                                                                tmp_path: Path) -> None:
    # the toy-lag plant's kp channel is limited to [0, 20]
    text = lag_profile.read_text()
    assert "high: 20.0" in text
    lag_profile.write_text(text.replace("high: 20.0", "high: 30.0"))
    code, _, err = invoke("dry-run", str(lag_profile), "--out", str(tmp_path / "run"))
    line = line_with(lag_profile, "high: 30.0")
    assert code == 2
    assert err == (f"carlatune: error: {lag_profile}:{line}: parameters.kp.high: 30 is above "
                   "the limits of channel 'kp' [0, 20] (driver.sim.plant toy-lag); the "
                   "parameter ranges over [0.1, 30]\n")
    assert not (tmp_path / "run").exists()


def test_the_lines_of_a_loaded_profile_fall_back_to_the_nearest_key() -> None:
    from carlatune.profile import parse_profile

    p = parse_profile(LAG_PROFILE, source=Path("lag.yaml"))
    lines = LAG_PROFILE.splitlines()
    kp = p.line_of(("parameters", "kp"))
    assert kp is not None and lines[kp - 1].lstrip().startswith("kp:")
    # `unit` is a default, not in the text: the parameter's own line stands for it
    assert p.line_of(("parameters", "kp", "unit")) == kp
    err = p.error(("parameters", "kp", "unit"), "a message")
    assert str(err) == f"lag.yaml:{kp}: parameters.kp.unit: a message" and err.line == kp


def test_corners_all_of_them_for_few_parameters_a_fixed_sample_for_many() -> None:
    few = {"a": (0.0, 1.0), "b": (2.0, 3.0), "c": (-1.0, 1.0)}
    got = [tuple(c.values()) for c in corners(few)]
    assert len(got) == 8 == len(set(got))
    assert set(got) == {(a, b, c) for a in (0.0, 1.0) for b in (2.0, 3.0) for c in (-1.0, 1.0)}
    many = {f"p{i}": (float(i), float(i) + 0.5) for i in range(13)}
    sample = [tuple(c.values()) for c in corners(many)]
    assert len(sample) == SAMPLED_CORNERS
    assert len(set(sample)) > SAMPLED_CORNERS // 2  # corners, not one corner over and over
    assert all(v in many[f"p{i}"] for c in sample for i, v in enumerate(c))
    assert sample == [tuple(c.values()) for c in corners(many)]  # the same on every run


# -- run against a real Modbus server: refused before a single write ----------------------

def toy(url: str, high: float, u: float) -> str:
    return toy_profile(
        "toy-bus", {"modbus": {"map": "toy.modbus.yaml", "url": url, "timeout": 0.5,
                               "retries": 1}},
        parameters={"gain": {"high": high}},
        trial={"duration": 2.0, "excitation": [{"at": 0.0, "write": {"u": u}}]},
        stop={"trials": 1})


@pytest.fixture
def counted(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[ServedModbus, list[int]]]:
    """The toy plant served over Modbus TCP, with every write request it receives counted
    (function code) before the device handles it."""
    srv = ServedModbus(f"tcp://127.0.0.1:{free_port()}")
    writes: list[int] = []
    handle = srv.device._action

    async def counting(function_code: int, start_address: int, address: int, count: int,
                       current: list[int], set_values: list[int] | list[bool] | None
                       ) -> ExcCodes | None:
        if function_code in WRITE_CODES:
            writes.append(function_code)
        return await handle(function_code, start_address, address, count, current, set_values)

    monkeypatch.setattr(srv.device, "_action", counting)
    with srv:
        yield srv, writes


@pytest.mark.timeout(60)
@pytest.mark.parametrize(("high", "u", "line_snippet", "key", "message"), [
    (8.0, 2.0, "high: 8.0", "parameters.gain.high",
     "8 is above the limits of channel 'gain' [0, 5] (driver.modbus.map toy.modbus.yaml)"),
    (5.0, 20.0, "u: 20.0", "trial.excitation[0].write.u",
     "20 is above the limits of channel 'u' [-10, 10] (driver.modbus.map toy.modbus.yaml)"),
])
def test_run_refuses_before_any_write_reaches_the_machine(
        counted: tuple[ServedModbus, list[int]], tmp_path: Path, high: float, u: float,
        line_snippet: str, key: str, message: str) -> None:
    srv, writes = counted
    (tmp_path / "toy.modbus.yaml").write_text(srv.map_text)
    path = tmp_path / "toy.yaml"
    path.write_text(toy(str(srv.url), high, u))
    code, _, err = invoke("run", str(path), "--yes", "--out", str(tmp_path / "run"))
    assert code == 2
    assert err.startswith(f"carlatune: error: {path}:{line_with(path, line_snippet)}: "
                          f"{key}: {message}"), err
    assert writes == [] and not (tmp_path / "run").exists()
    # the same run with the value inside the limits does write, and is counted
    path.write_text(toy(str(srv.url), 5.0, 2.0))
    code, _, err = invoke("run", str(path), "--yes", "--out", str(tmp_path / "run"),
                          "--quiet")
    assert code == 0, err
    assert writes
