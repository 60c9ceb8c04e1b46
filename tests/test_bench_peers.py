"""carlatune bench peers: the scoring, the smoke run, and the note or error without peers."""

from __future__ import annotations

import json
from typing import Any

import pytest
from click.testing import CliRunner

from carlatune.bench import peers
from carlatune.bench.peers import PEERS, ProblemRef, summarize
from carlatune.cli import main
from carlatune.profile import builtin_names, load_profile


def bench(*args: str) -> Any:
    return CliRunner().invoke(main, ["bench", "peers", *args])


def test_summarize_normalizes_and_takes_ratios_to_the_best_peer() -> None:
    ref = ProblemRef("fixed", "rho1")
    # rewards 0..2 on a problem whose range is [0, 2]: regret = 1 - r / 2
    results = [
        ("default", "rho1", 0, (2,), {"scores": [1.0, 2.0], "recommended": {2: 2.0}}),
        ("TPE", "rho1", 0, (2,), {"scores": [0.0, 1.0], "recommended": {2: 1.0}}),
        ("pycma", "rho1", 0, (2,), {"scores": [1.0, 1.0], "recommended": {2: 1.5}}),
    ]
    out = summarize([ref], results, {"rho1": (0.0, 2.0)}, [2], ["default"], ["TPE", "pycma"])
    rows = out["rho1"]["budgets"]["2"]
    assert rows["default"]["cumulative"] == pytest.approx(0.5)
    assert rows["TPE"]["cumulative"] == pytest.approx(1.5)
    assert rows["pycma"]["cumulative"] == pytest.approx(1.0)
    assert rows["default"]["ratio"] == pytest.approx(0.5)      # against pycma, the best
    assert rows["default"]["final"] == pytest.approx(0.0)
    assert rows["pycma"]["final"] == pytest.approx(0.25)
    assert rows["default"]["best_peer_final"] == pytest.approx(0.25)
    assert out["rho1"]["group"] == "smooth"


def test_quick_run_prints_every_problem_and_method() -> None:
    have = peers.peers_available()
    res: Any = bench("--quick", "--skip-missing", "--jobs", "1", "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["settings"]["missing"] == [p for p in PEERS if not have[p]]
    probs = data["problems"]
    assert {"rho1", "rho8", "rho9", "rho12", "linear-motor"} <= set(probs)
    for name, entry in probs.items():
        for budget in ("20", "40"):
            rows = entry["budgets"][budget]
            expected = {"default", "CARLA+"} | {p for p in PEERS if have[p]}
            if name in ("rho7", "rho8", "rho12") or (
                    name in builtin_names() and len(load_profile(name).parameters) > 1):
                expected.add("ESCARLA")  # only where there are several agents
            assert set(rows) == expected, name
            for row in rows.values():
                assert 0.0 <= row["final"] <= 1.0
                assert 0.0 <= row["cumulative"] <= int(budget)


def test_missing_peers_fail_with_one_line_or_are_skipped_with_a_note(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(peers, "peers_available", lambda: {p: False for p in PEERS})
    res: Any = bench("--quick", "--jobs", "1", "--no-machines")
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines() == [
        "carlatune: error: the peers need optuna, cmaes and cma: pip install "
        "'carlatune[peers]' (or run with --skip-missing)"]
    res = bench("--quick", "--jobs", "1", "--no-machines", "--skip-missing")
    assert res.exit_code == 0, res.output
    assert "note: left out (not installed): TPE, optuna-CMA, pycma" in res.output
    assert "no peer installed" in res.output


def test_bad_budgets_are_refused_by_name() -> None:
    res: Any = bench("--budgets", "50,x")
    assert res.exit_code == 2 and "--budgets" in res.stderr
