from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def root() -> Path:
    return ROOT


@pytest.fixture(autouse=True, scope="session")
def _toy_plants() -> None:
    """The test doubles of tests/toys.py, reachable by name like the thesis's plants."""
    from carlatune.drivers.sim.plant import register_plant

    register_plant("toy-lag", "tests.toys:LagPlant")


@pytest.fixture(autouse=True)
def _machine_locks(tmp_path_factory: pytest.TempPathFactory,
                   monkeypatch: pytest.MonkeyPatch) -> None:
    """Each test its own folder of machine locks (carlatune/machinelock.py), passed on to
    the processes it starts: the tests of other sessions on this computer serve machines
    too, and a lock left by one test must not be found by another."""
    monkeypatch.setenv("CARLATUNE_LOCK_DIR", str(tmp_path_factory.mktemp("locks")))


@pytest.fixture
def lag_profile(tmp_path: Path) -> Path:
    from tests.toys import LAG_PROFILE

    path = tmp_path / "lag.yaml"
    path.write_text(LAG_PROFILE)
    return path
