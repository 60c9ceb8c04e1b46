"""``carlatune bench loops``: the mechanism on one loop and a small budget (the numbers
themselves are in docs/performance.md)."""

from __future__ import annotations

from click.testing import CliRunner

from carlatune.bench.loops import LOOPS, measure, tables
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
