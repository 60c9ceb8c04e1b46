from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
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


@pytest.mark.parametrize("name", ["learners", "machines", "io", "peers", "plants", "startup"])
def test_every_benchmark_is_there_and_shows_its_help(name: str) -> None:
    from carlatune.bench import BENCHES

    assert name in BENCHES
    result = CliRunner().invoke(main, ["bench", name, "--help"])
    assert result.exit_code == 0, result.output
    assert f"Usage: main bench {name} " in result.output


def test_unknown_benchmark_is_bad_input() -> None:
    result = CliRunner().invoke(main, ["bench", "learner"])
    assert result.exit_code == 2
    assert "did you mean 'learners'" in result.output


def test_an_unexpected_error_is_one_line_without_debug(monkeypatch: pytest.MonkeyPatch) -> None:
    import carlatune.session

    def boom(*a: object, **k: object) -> None:
        raise ZeroDivisionError("oops")

    monkeypatch.setattr(carlatune.session, "plan", boom)
    result = CliRunner().invoke(main, ["dry-run", "linear-motor"])
    assert result.exit_code == 1
    assert result.stderr.strip() == ("carlatune: internal error: ZeroDivisionError: oops "
                                     "(carlatune --debug ... shows the traceback; please "
                                     "report it)")
    result = CliRunner().invoke(main, ["--debug", "dry-run", "linear-motor"])
    assert "Traceback" in result.stderr


def test_an_os_error_names_the_file(tmp_path: Path) -> None:
    blocked = tmp_path / "ro"
    blocked.write_text("not a folder")
    result = CliRunner().invoke(main, ["dry-run", "linear-motor", "--trials", "2", "--out",
                                       str(blocked / "run")])
    assert result.exit_code == 2
    assert str(blocked) in result.stderr and "Traceback" not in result.stderr
