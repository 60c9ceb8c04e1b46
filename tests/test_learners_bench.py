"""``carlatune bench learners`` runs end to end at tiny sizes and prints measured tables."""

from __future__ import annotations

import json

from click.testing import CliRunner

from carlatune.cli import main

TINY = ["bench", "learners", "--quick", "--runs", "1", "--trials", "60", "--functions", "2",
        "--jobs", "1"]


def test_quick_bench_prints_every_table() -> None:
    result = CliRunner().invoke(main, [*TINY, "--only", "bandits", "--only", "games",
                                       "--only", "table62"])
    assert result.exit_code == 0, result.output
    for title in ("Bandits (Fig 6.2, 6.3)", "Games (Fig 6.5)", "ESCARLA phases",
                  "Table 6.2"):
        assert title in result.output
    assert "rho1'" in result.output and "HOO" in result.output and "rho12" in result.output


def test_quick_bench_json_has_measured_numbers() -> None:
    result = CliRunner().invoke(main, [*TINY, "--json", "--only", "speed", "--only", "memory"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    rows = data["speed"]["rows"]
    assert [r["k"] for r in rows] == [1000, 10000]
    assert all(r["mixture_s"] > 0 and r["grid_s"] > 0 for r in rows)
    memory = data["memory"]
    assert memory["stored_bells"] <= memory["cap"]
    assert memory["folded_bells"] + memory["stored_bells"] <= memory["tells"]
    assert 0.0 <= memory["cdf_sup_difference"] < 0.01
