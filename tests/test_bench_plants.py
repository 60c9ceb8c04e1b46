"""carlatune bench plants: every built-in plant measured bare and through the driver."""

from __future__ import annotations

import json

from carlatune.drivers.sim.plant import builtin_plants
from click.testing import CliRunner

from carlatune.bench.plants import bare_round, plant_profiles
from carlatune.cli import main


def test_quick_run_measures_every_builtin_plant() -> None:
    r = CliRunner().invoke(main, ["bench", "plants", "--quick", "--json"])
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)
    assert sorted(res["plants"]) == builtin_plants()
    for name, row in res["plants"].items():
        assert row["profile"] == name
        # measured (the numbers themselves depend on the machine and its load)
        assert row["steps_per_s"] > 0 and row["driver_s"] > 0
        assert all(len(v) == res["settings"]["rounds"] for v in row["rounds"].values())
        assert row["steps_per_trial"] >= 2  # at least the start step and the release


def test_steps_per_trial_follow_the_plant_trial_length() -> None:
    # the reservoirs' episode is 50 time units of dt 1: 50 steps to done, then the release
    _, per_trial = bare_round("reservoirs", 0.02, 0)
    assert per_trial == 51
    assert plant_profiles()["tractor"] == "tractor"


def test_an_unknown_plant_is_one_line_naming_it() -> None:
    r = CliRunner().invoke(main, ["bench", "plants", "--only", "tracter"])
    assert r.exit_code == 2
    assert r.output.strip().splitlines() == [
        "carlatune: error: --only: unknown plant 'tracter' (did you mean 'tractor'?); known: "
        + ", ".join(builtin_plants())]
