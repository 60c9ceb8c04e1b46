"""The command line's start-up: what it imports to answer, not how long it takes.

``carlatune --help`` and a refused profile name must not load numpy, scipy, matplotlib,
the learners or the field-bus libraries; each command's module loads when it runs.
"""

from __future__ import annotations

import json
import subprocess
import sys

import click
import pytest
from click.testing import CliRunner

from carlatune.bench.startup import COMMANDS as MEASURED
from carlatune.cli import main
from carlatune.commands import COMMANDS

#: packages (and their submodules) that answering a refusal or --help must not import
HEAVY = ("numpy", "scipy", "matplotlib", "carlatune.learners", "pymodbus", "can", "cantools")

PROBE = """
import json, sys
from carlatune.cli import main
code = None
if len(sys.argv) > 1:
    try:
        main(sys.argv[1:], prog_name="carlatune")
    except SystemExit as exit:
        code = exit.code
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""


def loaded(*args: str) -> tuple[object, list[str]]:
    """The exit code of ``carlatune ARGS`` in a fresh interpreter, and the modules it had
    imported by then (with no ARGS: after ``import carlatune.cli`` alone)."""
    done = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True,
                          text=True, timeout=120, check=True)
    out = json.loads(done.stdout.strip().splitlines()[-1])
    return out["code"], out["modules"]


def heavy(modules: list[str]) -> list[str]:
    return [m for m in modules if any(m == h or m.startswith(h + ".") for h in HEAVY)]


@pytest.mark.parametrize("args", [(), ("--help",), ("dry-run", "lineer-motor"),
                                  ("run", "no-such-profile"), ("dry-run", "--help"),
                                  ("profiles", "show", "lineer-motor"), ("bench", "--help"),
                                  ("identify", "no-such-profile"), ("identify", "--help")])
def test_answering_imports_nothing_heavy(args: tuple[str, ...]) -> None:
    code, modules = loaded(*args)
    assert code in (None, 0, 2)
    assert heavy(modules) == []


def test_a_command_imports_its_own_module_only() -> None:
    _, modules = loaded("--help")
    assert not [m for m in modules if m.startswith("carlatune.commands.")
                and m != "carlatune.commands.lazy"]
    code, modules = loaded("profiles", "show", "lineer-motor")
    assert code == 2
    assert "carlatune.commands.profiles" in modules
    assert "carlatune.commands.tune" not in modules


def test_listed_helps_are_the_commands_own() -> None:
    # the group lists commands from the registry without importing them: the lines must
    # be what each command would say of itself
    for name in COMMANDS:
        command = main.load(name)
        assert isinstance(command, click.Command)
        assert command.name == name
        for limit in (30, 45, 70, 1000):
            assert main.listed_help(name, limit) == command.get_short_help_str(limit)


def test_help_lists_the_commands_as_an_eager_group_would() -> None:
    eager = click.Group(main.name, help=main.help, params=main.params,
                        context_settings=main.context_settings)
    for name in COMMANDS:
        eager.add_command(main.load(name), name)
    lazy = CliRunner().invoke(main, ["--help"])
    assert lazy.exit_code == 0
    assert lazy.stdout == CliRunner().invoke(eager, ["--help"]).stdout


def test_the_startup_bench_checks_what_it_measures() -> None:
    # the refused name is refused (exit 2) and --help answers (0); the bench checks both
    r = CliRunner().invoke(main, ["bench", "startup", "--runs", "1", "--json"])
    assert r.exit_code == 0, r.output
    result = json.loads(r.stdout)
    assert set(result["commands"]) == set(MEASURED)
    assert result["commands"]["python -c pass"]["ratio"] == 1.0
    assert all(len(c["runs_s"]) == 1 for c in result["commands"].values())
