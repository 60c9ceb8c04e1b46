"""``carlatune bench loops``: the mechanism on one loop and a small budget (the numbers
themselves are in docs/performance.md)."""

from __future__ import annotations

from click.testing import CliRunner

from carlatune.bench.loops import LOOPS, RANDOM_KINDS, measure, random_loops, tables
from carlatune.cli import main


def test_one_loop_against_its_optimum_rule_and_baseline() -> None:
    results = measure(["sopdt"], seeds=2, budgets=(3,), start="rule")
    r = results["sopdt"]
    # the optimum is the least cost found: no worse than the rule it started from, and
    # the template's slow baseline is far from it
    assert r["optimum"] <= r["rule"]
    assert r["baseline"] > 1.2 * r["optimum"]
    assert r["best_rule"] == "simc"
    assert len(r["tuned"]["3"]) == 2
    assert all(cost >= r["optimum"] * 0.999 for cost in r["tuned"]["3"])
    # a run that kept the start or the baseline is scored at those very gains
    for cost, kept in zip(r["tuned"]["3"], r["recommends"]["3"], strict=True):
        assert kept in ("tuned", "start", "baseline")
        assert kept == "tuned" or cost == r[{"start": "rule", "baseline": "baseline"}[kept]]
    text = tables(results, (3,), 2, "rule")
    assert "tuned from the rule: median cost over 2 seeds" in text
    assert "sopdt" in text


def test_the_loops_and_the_refusals() -> None:
    assert set(LOOPS) == {"fopdt-lag", "fopdt-delay", "sopdt", "integrating"}
    r = CliRunner().invoke(main, ["bench", "loops", "--budgets", "x"])
    assert r.exit_code == 2 and "--budgets: 'x' is not a list of integers" in r.stderr


def test_a_random_population_is_drawn_the_same_for_a_seed_inside_the_box() -> None:
    loops = random_loops(7, seed=3)
    assert loops == random_loops(7, seed=3) != random_loops(7, seed=4)
    assert [kind for kind, _, _ in loops.values()] == \
        [RANDOM_KINDS[i % 3] for i in range(7)]
    for kind, parameters, baseline in loops.values():
        assert 0.2 <= baseline["kp"] <= 5.0 and 0.0 < baseline["ki"] <= 1.0
        assert baseline["kd"] == 0.0
        assert parameters["K"] > 0 and 0 < parameters["L"] <= 5.0
        assert kind != "fopdt" or 2.0 <= parameters["T"] <= 8.0


def test_a_population_run_prints_each_loop_and_the_summary() -> None:
    r = CliRunner().invoke(main, ["bench", "loops", "--random", "2", "--random-seed", "1",
                                  "--seeds", "1", "--budgets", "2"])
    assert r.exit_code == 0, r.output
    names = list(random_loops(2, seed=1))
    assert all(n in r.output for n in names)
    summary = r.output.split("the population:")[1].splitlines()
    row = summary[-1].split()
    # 2 trials, 2 loops; no loop tuned in two trials beats its optimum by much
    assert row[:2] == ["2", "2"] and float(row[2]) >= 0.99
    refused = CliRunner().invoke(main, ["bench", "loops", "--random", "2", "--only", "sopdt"])
    assert refused.exit_code == 2 and "--only" in refused.stderr
