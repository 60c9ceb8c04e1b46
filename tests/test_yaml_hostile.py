"""Hostile YAML, through the real command line: one line on stderr and exit 2, never an
internal error, a traceback or a run directory; and the loader's limits in memory."""

from __future__ import annotations

import os
import re
import subprocess
import tempfile
import threading
from pathlib import Path

import pytest

from carlatune.yamlload import MAX_DEPTH, MAX_NODES
from tests.clihelp import command

ROOT = Path(__file__).resolve().parent.parent
PROFILES = ROOT / "profiles"

#: nine aliases of nine aliases ... nine levels deep: 9**9 strings once expanded, 1 kB here
LAUGHS = "".join(
    f"{a}: &{a} [{', '.join([f'*{b}'] * 9) if b else ', '.join(['lol'] * 9)}]\n"
    for a, b in zip("abcdefghi", ["", *"abcdefgh"], strict=True))


def _run(*args: str) -> tuple[int, str, int]:
    """The command's exit code, its stderr, and its peak resident memory in kB (this child's
    own, from wait4: the memory bound is counted, not timed)."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen(command(*args), stdout=subprocess.DEVNULL, stderr=err,
                                text=True, env=env)
        # a bound only a hung command reaches: kill it, and the exit code says so
        watchdog = threading.Timer(120.0, proc.kill)
        watchdog.start()
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        finally:
            watchdog.cancel()
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        return proc.returncode, err.read(), usage.ru_maxrss


def _hostile_profiles(tmp: Path) -> dict[str, tuple[Path, str]]:
    """Case -> (profile file, what its error line must say)."""
    fopdt = (PROFILES / "fopdt-pid.yaml").read_text()
    cases: dict[str, tuple[bytes | str, str]] = {
        "billion-laughs": (LAUGHS, rf"laughs\.yaml:\d+: more than {MAX_NODES} nodes"),
        "deep-lists": ("[" * 10_000 + "]" * 10_000, rf"nested deeper than {MAX_DEPTH}"),
        "deep-maps": ("{a: " * 10_000 + "}" * 10_000, rf"nested deeper than {MAX_DEPTH}"),
        "deep-flow": ("{" * 10_000 + "}" * 10_000, rf"nested deeper than {MAX_DEPTH}"),
        "inf-duration": (fopdt.replace("  duration: 125.0", "  duration: .inf"),
                         r":\d+: trial\.duration: must be a finite number, not inf"),
        "nan-settle": (fopdt.replace("  settle: 20.0", "  settle: .nan"),
                       r":\d+: trial\.settle: must be a finite number, not nan"),
        "negative-rest": (fopdt.replace("trial:\n", "trial:\n  rest: -1\n"),
                          r":\d+: trial\.rest: -1 is below the minimum 0"),
        "day-long-settle": (fopdt.replace("  settle: 20.0", "  settle: 1.0e+9"),
                            r":\d+: trial\.settle: 1000000000.0 is above the maximum 86400"),
        "not-utf8": (fopdt.encode().replace(b"A generic", b"A g\xe9n\xe9ric"),
                     r":\d+: the profile is not UTF-8 text \(byte 0xe9 at offset \d+\)"),
        "integer-key": (fopdt.replace("  kd: {", "  5: {"),
                        r":\d+: parameters: key '5' is not a name"),
        "5MB-list": ("a: [" + ",".join(["1"] * 2_500_000) + "]\n",
                     r"larger than the limit of 1000000 bytes"),
    }
    out = {}
    for name, (content, expected) in cases.items():
        path = tmp / ("laughs.yaml" if name == "billion-laughs" else f"{name}.yaml")
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
        out[name] = (path, expected)
    assert "duration: .inf" in out["inf-duration"][0].read_text()
    return out


CASES = ["billion-laughs", "deep-lists", "deep-maps", "deep-flow", "inf-duration",
         "nan-settle", "negative-rest", "day-long-settle", "not-utf8", "integer-key",
         "5MB-list"]


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("how", ["validate", "dry-run"])
def test_a_hostile_profile_is_one_line_and_exit_2(tmp_path: Path, case: str, how: str
                                                 ) -> None:
    path, expected = _hostile_profiles(tmp_path)[case]
    out = tmp_path / "run"
    args = (["profiles", "validate", str(path)] if how == "validate"
            else ["dry-run", "-q", "--trials", "2", "--out", str(out), str(path)])
    code, err, peak_kb = _run(*args)
    assert code == 2, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("carlatune: error: ") and "Traceback" not in err
    assert re.search(expected, lines[0]), lines[0]
    assert not out.exists()
    assert peak_kb < 200_000, f"{peak_kb} kB"


def _fieldbus_copy(tmp: Path, map_bytes: bytes) -> Path:
    """A copy of fopdt-pid-modbus whose register map is ``map_bytes``."""
    (tmp / "maps").mkdir()
    (tmp / "maps" / "fopdt-pid.modbus.yaml").write_bytes(map_bytes)
    profile = tmp / "loop.yaml"
    profile.write_text((PROFILES / "fopdt-pid-modbus.yaml").read_text())
    return profile


MAP = (PROFILES / "maps" / "fopdt-pid.modbus.yaml").read_bytes()
MAP_CASES = {
    "not-utf8": (MAP.replace(b"proportional gain", b"gain proportionn\xe9l"),
                 r"fopdt-pid\.modbus\.yaml:\d+: the register map is not UTF-8 text "
                 r"\(byte 0xe9 at offset \d+\)"),
    "integer-key": (MAP.replace(b"\n  ki:\n", b"\n  7:\n"),
                    r"fopdt-pid\.modbus\.yaml:\d+: channels: key '7' is not a name"),
    "billion-laughs": (MAP + b"\n" + LAUGHS.replace("a:", "machine2:").encode(),
                       rf"fopdt-pid\.modbus\.yaml:\d+: more than {MAX_NODES} nodes"),
    "bad-address": (MAP.replace(b"    address: 2\n", b"    address: 70000\n", 1),
                    r"fopdt-pid\.modbus\.yaml:\d+: channels\.ki\.address: 70000 is not in"),
}


@pytest.mark.parametrize("case", list(MAP_CASES))
@pytest.mark.parametrize("how", ["validate", "run"])
def test_a_hostile_register_map_is_one_line_with_its_line(tmp_path: Path, case: str,
                                                          how: str) -> None:
    """A dry run simulates the machine and reads no map: ``run`` reads it, and refuses it
    before anything is opened (there is no server here) or a run directory made."""
    content, expected = MAP_CASES[case]
    profile = _fieldbus_copy(tmp_path, content)
    out = tmp_path / "run"
    args = (["profiles", "validate", str(profile)] if how == "validate"
            else ["run", "--yes", "-q", "--out", str(out), str(profile)])
    code, err, _ = _run(*args)
    assert code == 2, err
    lines = err.splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert re.search(expected, lines[0]), lines[0]
    assert not out.exists()
