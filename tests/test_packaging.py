"""The wheel installs carlatune.drivers and carlatune.profiles, never a bare top-level package."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    # from a copy of the sources: setuptools reuses a checkout's build/ folder, where files
    # deleted from the sources live on and would end up in the wheel
    source = tmp_path_factory.mktemp("source") / "carlatune"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "dist", "runs", "*.egg-info", "__pycache__", ".*_cache"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(out), str(source)], check=True)
    (found,) = out.glob("carlatune-*.whl")
    return found


def test_wheel_has_no_bare_top_level_packages(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/", 1)[0] for n in names}
    assert {t for t in tops if not t.startswith("carlatune")} == set()
    assert "carlatune/drivers/base.py" in names
    assert "carlatune/profiles/__init__.py" in names
    assert "carlatune/profiles/linear-motor.yaml" in names
    assert "carlatune/profiles/schema.json" in names
    assert "carlatune/profiles/maps/linear-motor.dbc" in names


def test_wheel_holds_no_writer_into_the_source_tree(wheel: Path) -> None:
    """The generators of profiles/ and of the schema are tools of a checkout (tools/): the
    installed code finds its data through importlib.resources, never by walking up from
    its own ``__file__`` to where a checkout keeps its sources."""
    archive = zipfile.ZipFile(wheel)
    modules = [n for n in archive.namelist() if n.endswith(".py")]
    assert "carlatune/drivers/serve/maps.py" in modules  # the in-memory builders stay
    for gone in ("carlatune/drivers/serve/profiles.py", "carlatune/drivers/serve/generated.py",
                 "carlatune/profile/__main__.py"):
        assert gone not in modules
    assert [n for n in modules if "__file__" in archive.read(n).decode("utf-8")] == []


@pytest.mark.slow
def test_fresh_venv_from_wheel(wheel: Path, tmp_path: Path) -> None:
    """pip install of the wheel into a new venv: --help works, profiles are found, no
    top-level ``drivers``."""
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", str(wheel)], check=True)
    clean = {k: v for k, v in os.environ.items() if k not in {"PYTHONPATH"}}
    run = lambda *a: subprocess.run([str(py), *a], cwd=tmp_path, env=clean,  # noqa: E731
                                    capture_output=True, text=True)
    assert run("-m", "carlatune", "--help").returncode == 0
    assert (env_dir / "bin" / "carlatune").exists()
    assert run("-c", "import drivers").returncode != 0
    found = run("-c", "from importlib.resources import files; "
                      "print(sorted(p.name for p in files('carlatune.profiles').iterdir()))")
    assert found.returncode == 0 and "linear-motor.yaml" in found.stdout, found.stderr
    dry = run("-m", "carlatune", "dry-run", "linear-motor", "--trials", "3", "--json",
              "--out", str(tmp_path / "run"))
    assert dry.returncode == 0, dry.stderr
