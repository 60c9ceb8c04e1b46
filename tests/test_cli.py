from __future__ import annotations

import subprocess
import sys

from click.testing import CliRunner

from carlatune import __version__
from carlatune.cli import main


def test_version() -> None:
    result = CliRunner().invoke(main, ["--version"])
    assert result.exit_code == 0
    assert __version__ in result.output


def test_help_lists_every_subcommand() -> None:
    result = CliRunner().invoke(main, ["--help"])
    assert result.exit_code == 0
    for name in ["dry-run", "run", "resume", "export", "report", "profiles", "serve", "bench"]:
        assert name in result.output


def test_console_entry_in_subprocess() -> None:
    out = subprocess.run([sys.executable, "-m", "carlatune", "--help"], capture_output=True,
                         text=True, check=True)
    assert "carlatune" in out.stdout


def test_unbuilt_benchmark_says_so_and_exits_3() -> None:
    from carlatune.bench import BENCHES

    for name, (module, _) in BENCHES.items():
        try:
            __import__(module)
        except ModuleNotFoundError:
            result = CliRunner().invoke(main, ["bench", name])
            assert result.exit_code == 3, result.output
            assert "not built yet" in result.output


def test_unknown_benchmark_is_bad_input() -> None:
    result = CliRunner().invoke(main, ["bench", "learner"])
    assert result.exit_code == 2
    assert "did you mean 'learners'" in result.output
