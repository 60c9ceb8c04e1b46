"""carlatune bench peers: the scoring, the smoke run, and the note or error without peers."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from carlatune.bench import peers
from carlatune.bench.peers import (
    PEERS,
    ProblemRef,
    has_own_learner,
    machine_range,
    summarize,
)
from carlatune.bench.peers_machines import REFERENCES, MachineEvaluator, reference_score
from carlatune.cli import main
from carlatune.profile import builtin_names, load_profile
from carlatune.profile.load import builtin_dir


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


def test_target_check_reads_machines_as_run_with_their_profiles_learner() -> None:
    def row(ratio: float) -> dict[str, float]:
        return {"ratio": ratio, "final": 0.0, "best_peer_final": 0.0}

    results = {
        "m1": {"group": "machine", "budgets": {"100": {"default": row(2.0),
                                                       "profile": row(0.5)}}},
        "m2": {"group": "machine", "budgets": {"100": {"default": row(0.5)}}},
        "rho1": {"group": "smooth", "budgets": {"100": {"default": row(1.2),
                                                        "profile": row(9.0)}}},
    }
    lines = peers.render_summary(results, [100], ["TPE"]).splitlines()
    machine = next(line.split() for line in lines if " machine " in line)
    smooth = next(line.split() for line in lines if " smooth " in line)
    # default: geo mean of 2.0 and 0.5, worst 2.0; as run: 0.5 and 0.5
    assert machine[2:4] == ["1.00", "2.00"] and machine[-2:] == ["0.50", "0.50"]
    # a function has no profile: only the default's columns are filled
    assert smooth[2:4] == ["1.20", "1.20"] and len(smooth) == 6


def test_machine_range_takes_the_best_answer_median_over_seeds() -> None:
    # two methods, three seeds: B's answers are better on most seeds, A has one lucky score
    # that would put A's mean (-1/3) above B's
    results = [
        ("A", "m", 0, (2,), {"scores": [-5.0, -1.0], "recommended": {2: 3.0}}),
        ("A", "m", 1, (2,), {"scores": [-3.0, -2.0], "recommended": {2: -2.0}}),
        ("A", "m", 2, (2,), {"scores": [-3.0, -2.0], "recommended": {2: -2.0}}),
        ("B", "m", 0, (2,), {"scores": [-9.0, -1.5], "recommended": {2: -1.0}}),
        ("B", "m", 1, (2,), {"scores": [-2.0, -1.5], "recommended": {2: -1.2}}),
        ("B", "m", 2, (2,), {"scores": [-2.0, -1.5], "recommended": {2: -0.8}}),
    ]
    assert machine_range(results, []) == (-9.0, -1.0)   # not A's lucky 3.0, nor its mean
    assert machine_range(results, [-0.5, -0.3, -9.0]) == (-9.0, -0.5)  # the known optimum's


def _expected_methods(name: str, have: dict[str, bool]) -> set[str]:
    expected = {"default", "CARLA+"} | {p for p in PEERS if have[p]}
    machine = name in builtin_names()
    if name in ("rho7", "rho8", "rho12") or (machine and len(load_profile(name).parameters) > 1):
        expected.add("ESCARLA")  # only where there are several agents
    if machine and has_own_learner(ProblemRef("machine", name), ["default", "CARLA+"]):
        expected.add("profile")
    return expected


def test_quick_run_prints_every_problem_and_method() -> None:
    have = peers.peers_available()
    # the test functions and two machines: one parameter with a known optimum, and two
    # agents of an ESCARLA profile without one (every machine: the next tests)
    res: Any = bench("--quick", "--skip-missing", "--jobs", "1", "--json", "--only", "rho1",
                     "--only", "rho8", "--only", "rho9", "--only", "rho12",
                     "--only", "linear-motor", "--only", "reservoirs")
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["settings"]["missing"] == [p for p in PEERS if not have[p]]
    assert data["settings"]["machines"] == ["linear-motor", "reservoirs"]
    probs = data["problems"]
    assert set(probs) == {"rho1", "rho8", "rho9", "rho12", "linear-motor", "reservoirs"}
    for name, entry in probs.items():
        for budget in ("20", "40"):
            rows = entry["budgets"][budget]
            assert set(rows) == _expected_methods(name, have), name
            for row in rows.values():
                assert 0.0 <= row["final"] <= 1.0
                assert 0.0 <= row["cumulative"] <= int(budget)
    motor, tanks = probs["linear-motor"]["range"], probs["reservoirs"]["range"]
    assert motor["lo"] < motor["hi"] and tanks["lo"] < tanks["hi"]
    # the known optimum's reward bounds the range from above; the reservoirs have none
    assert motor["reference"] is not None and motor["hi"] >= motor["reference"] > 0.99
    assert tanks["reference"] is None


def test_no_functions_runs_the_machines_alone() -> None:
    res: Any = bench("--quick", "--skip-missing", "--jobs", "1", "--json", "--no-functions",
                     "--only", "double-integrator")
    assert res.exit_code == 0, res.output
    probs = json.loads(res.output)["problems"]
    assert list(probs) == ["double-integrator"]
    rows = probs["double-integrator"]["budgets"]["40"]
    assert 0.0 <= rows["default"]["final"] <= 1.0
    assert probs["double-integrator"]["seconds"] > 0.0


def test_aborts_fail_the_worst_trials_and_a_variant_may_tell_them_a_penalty() -> None:
    """With --aborts a test function's worst trials fail: the default learner is told so
    (tell_failed), a failed_reward variant is told that reward instead, and they differ;
    without aborts the failed_reward variant is the default."""
    args = ("--quick", "--skip-missing", "--jobs", "1", "--json", "--no-ablations",
            "--no-machines", "--only", "rho1", "--variant", 'told={"failed_reward": -1000}')
    plain = json.loads(bench(*args).output)["problems"]["rho1"]["budgets"]["40"]
    res: Any = bench(*args, "--aborts", "0.5")
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["settings"]["aborts"] == 0.5
    rows = data["problems"]["rho1"]["budgets"]["40"]
    assert plain["told"] == plain["default"]
    assert rows["told"]["cumulative"] != rows["default"]["cumulative"]
    bad = bench(*args[:-1], 'told={"failed_reward": "low"}')
    assert bad.exit_code == 2 and "'failed_reward' must be a finite number" in bad.output


def test_a_variant_is_a_column_run_in_the_workers_with_its_own_options() -> None:
    # two worker processes: each job carries its variant's learner; a variant with the
    # default's options (or CARLA+'s kind) repeats that column exactly, another differs
    res: Any = bench("--quick", "--skip-missing", "--jobs", "2", "--json", "--no-ablations",
                     "--only", "rho1", "--only", "double-integrator",
                     "--variant", "same={}", "--variant", 'thesis={"kind": "carla"}',
                     "--variant", 'fast={"alpha": 1.5, "spread_end": 0.05}')
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["settings"]["variants"]["fast"] == {"kind": "carla-budget", "alpha": 1.5,
                                                    "spread_end": 0.05}
    for name in ("rho1", "double-integrator"):
        rows = data["problems"][name]["budgets"]["40"]
        assert rows["same"] == rows["default"]
        assert rows["thesis"] == rows["CARLA+"]
        assert rows["fast"]["cumulative"] != rows["default"]["cumulative"]


def test_a_variant_like_the_profiles_learner_leaves_the_profile_column_in() -> None:
    # the tractor's profile sets spread_end 0.01: a variant with the same options is a
    # column of its own, and the machine as run is still read from "profile"
    res: Any = bench("--quick", "--skip-missing", "--jobs", "1", "--json", "--no-ablations",
                     "--only", "tractor",
                     "--variant", 'tr={"spread_end": 0.01}')
    assert res.exit_code == 0, res.output
    rows = json.loads(res.output)["problems"]["tractor"]["budgets"]["20"]
    assert rows["profile"] == rows["tr"]


@pytest.mark.parametrize(("text", "culprit"), [
    ("alpha", "expected LABEL=JSON"),
    ("default={}", "label 'default' is already a column"),
    ('a={"alpha": 3}', "option 'alpha' must be a float in (0, 2)"),
    ('a={"kind": "carla-bugdet"}', "unknown learner 'carla-bugdet'"),
    ("a=[1]", "a JSON object is needed"),
    ("a={alpha", "not JSON"),
])
def test_a_bad_variant_stops_the_command_with_one_line(text: str, culprit: str) -> None:
    res: Any = bench("--quick", "--skip-missing", "--only", "rho1", "--variant", text)
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "--variant" in lines[0] and culprit in lines[0], lines
    assert "Budget" not in res.output


def test_only_refuses_an_unknown_problem_by_name() -> None:
    res: Any = bench("--quick", "--only", "linear-motr")
    assert res.exit_code == 2
    assert "--only: no problem 'linear-motr'" in res.stderr and "linear-motor" in res.stderr
    res = bench("--quick", "--skip-missing", "--no-machines", "--only", "linear-motor")
    assert res.exit_code == 2 and "nothing to run" in res.stderr


def _noisy_double_integrator(tmp_path: Path) -> Path:
    text = (builtin_dir() / "double-integrator.yaml").read_text()
    assert "    plant: double-integrator\n" in text
    text = text.replace("    plant: double-integrator\n", "    plant: double-integrator\n"
                        "    options: {process_noise: 0.01}\n")
    path = tmp_path / "noisy.yaml"
    path.write_text(text.replace("name: double-integrator", "name: noisy-integrator"))
    return path


def test_a_profile_file_of_a_simulated_plant_is_a_machine_row(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``--only FILE`` benchmarks one's own simulated profile: a machine row named by the
    path as given, even with --no-machines, its learner and options in the profile column;
    no known optimum (only the built-in machines have one)."""
    have = peers.peers_available()
    _noisy_double_integrator(tmp_path)
    monkeypatch.chdir(tmp_path)
    res: Any = bench("--quick", "--skip-missing", "--jobs", "1", "--json", "--no-machines",
                     "--only", "noisy.yaml", "--only", "rho1")
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["settings"]["machines"] == ["noisy.yaml"]
    probs = data["problems"]
    assert set(probs) == {"noisy.yaml", "rho1"}
    expected = _expected_methods("double-integrator", have)
    for budget in ("20", "40"):
        assert set(probs["noisy.yaml"]["budgets"][budget]) == expected
    row = probs["noisy.yaml"]
    assert row["group"] == "machine" and row["range"]["reference"] is None
    assert row["range"]["lo"] < row["range"]["hi"]


def test_a_field_bus_profile_file_is_a_row_of_the_machine_it_dry_runs_against() -> None:
    # the own loop's template: a Modbus profile whose `machine` is a simulated plant
    path = str(builtin_dir() / "pid-loop.yaml")
    res: Any = bench("--quick", "--skip-missing", "--jobs", "1", "--json", "--no-machines",
                     "--only", path)
    assert res.exit_code == 0, res.output
    probs = json.loads(res.output)["problems"]
    assert list(probs) == [path] and set(probs[path]["budgets"]["40"]) >= {"default"}


def _own_loop(tmp_path: Path) -> Path:
    """The own loop's template, copied with its map, for a drive nothing here simulates."""
    text = (builtin_dir() / "pid-loop.yaml").read_text()
    assert "\nmachine: pid-loop-sim" in text
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "pid-loop.modbus.yaml").write_text(
        (builtin_dir() / "maps" / "pid-loop.modbus.yaml").read_text())
    path = tmp_path / "my-loop.yaml"
    path.write_text(text.replace("\nmachine: pid-loop-sim", "\nmachine: my-own-drive"))
    return path


def test_a_profile_file_runs_against_a_process_model(tmp_path: Path) -> None:
    """``--model``: the own loop's profile, whose drive nothing simulates, benchmarked on
    a model of its process, as ``dry-run --model`` rehearses it."""
    path = str(_own_loop(tmp_path))
    args = ("--quick", "--skip-missing", "--jobs", "1", "--json", "--no-machines",
            "--no-ablations", "--only", path)
    res: Any = bench(*args)
    assert res.exit_code == 2 and "is not a simulated one" in res.stderr
    slow: Any = bench(*args, "--model", "fopdt:K=2,T=5,L=0.5")
    fast: Any = bench(*args, "--model", "fopdt:K=2,T=1,L=0.1")
    assert slow.exit_code == 0 and fast.exit_code == 0, (slow.output, fast.output)
    a, b = json.loads(slow.output), json.loads(fast.output)
    assert a["settings"]["model"] == "fopdt:K=2,T=5,L=0.5"
    assert list(a["problems"]) == [path] and a["problems"][path]["range"]["reference"] is None
    # the model is what the trials ran on: another process, another range of rewards
    assert a["problems"][path]["range"] != b["problems"][path]["range"]


@pytest.mark.parametrize(("extra", "culprit"), [
    (("--only", "rho1"), "--model: it simulates the loop of a profile file"),
    (("--only", "FILE"), "nosie: unknown key"),
])
def test_a_model_without_a_file_or_a_bad_one_is_one_line(
        tmp_path: Path, extra: tuple[str, str], culprit: str) -> None:
    spec = "fopdt:K=2,T=5,L=0.5" if extra[1] == "rho1" else "fopdt:K=2,T=5,L=0.5,nosie=1"
    only = [str(_own_loop(tmp_path)) if v == "FILE" else v for v in extra]
    res: Any = bench("--quick", "--skip-missing", *only, "--model", spec)
    assert res.exit_code == 2, res.output
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and culprit in lines[0], lines


@pytest.mark.parametrize("case", ["missing", "no-plant", "broken"])
def test_a_profile_file_that_cannot_be_a_row_is_one_line(tmp_path: Path, case: str) -> None:
    path = tmp_path / f"{case}.yaml"
    if case == "no-plant":
        text = (builtin_dir() / "pid-loop.yaml").read_text()
        assert "\nmachine: pid-loop-sim" in text
        path.write_text(text.replace("\nmachine: pid-loop-sim", "\nmachine: my-own-drive"))
        culprit = "'machine' ('my-own-drive') is not a simulated one"
    elif case == "broken":
        path.write_text("name: [unclosed\n")
        culprit = str(path)
    else:
        culprit = f"--only: no profile file {str(path)!r}"
    res: Any = bench("--quick", "--skip-missing", "--only", str(path))
    assert res.exit_code == 2, res.output
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and culprit in lines[0], lines
    assert "Budget" not in res.output


@pytest.mark.parametrize("name", peers.simulated_profiles())
def test_every_simulated_machine_is_a_joint_problem_scored_on_a_copy(name: str) -> None:
    profile = load_profile(name)
    ev = MachineEvaluator(name, 3)
    twin = MachineEvaluator(name, 3)
    try:
        assert list(ev.bounds) == list(profile.parameters)   # every agent: one joint action
        lows = {n: lo for n, (lo, _) in ev.bounds.items()}
        highs = {n: hi for n, (_, hi) in ev.bounds.items()}
        first = ev.observe(lows, 0)
        assert first == twin.observe(lows, 0)
        # scoring a recommendation leaves the run's plant as it was
        ev.score(highs)
        assert ev.observe(dict(ev.baseline or lows), 1) == \
            twin.observe(dict(twin.baseline or lows), 1)
        ref = ev.reference()
        assert (ref is None) == (name not in REFERENCES)
        if ref is not None:
            assert all(lows[n] <= v <= highs[n] for n, v in ref.items())
    finally:
        ev.close()
        twin.close()
    if name in ("linear-motor", "double-integrator"):
        # a model-computed optimum beats the baseline on its own plant
        base = MachineEvaluator(name, 3)
        try:
            baseline = base.score(dict(base.baseline or {}))
        finally:
            base.close()
        score = reference_score(name, 3)
        assert score is not None and score > baseline


def test_missing_peers_fail_with_one_line_or_are_skipped_with_a_note(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(peers, "peers_available", lambda: {p: False for p in PEERS})
    res: Any = bench("--quick", "--jobs", "1", "--no-machines")
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines() == [
        "carlatune: error: the peers need optuna, cmaes, cma, nevergrad, fcmaes and "
        "scikit-optimize: pip install 'carlatune[peers]' (or run with --skip-missing)"]
    res = bench("--quick", "--jobs", "1", "--no-machines", "--skip-missing")
    assert res.exit_code == 0, res.output
    assert "note: left out (not installed): TPE, optuna-CMA, pycma, NGOpt, NGOpt-nf, " \
        "OnePlusOne, GP-BO" in res.output
    assert "no peer installed" in res.output


def test_bad_budgets_are_refused_by_name() -> None:
    res: Any = bench("--budgets", "50,x")
    assert res.exit_code == 2 and "--budgets" in res.stderr


class Recording:
    """A problem that keeps every candidate it is asked to run."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.bounds = inner.bounds
        self.baseline = inner.baseline
        self.asked: list[dict[str, float]] = []

    def observe(self, cand: Any, k: int) -> tuple[float | None, float]:
        self.asked.append(dict(cand))
        return self.inner.observe(cand, k)

    def score(self, cand: Any) -> float:
        return self.inner.score(cand)

    def close(self) -> None:
        self.inner.close()


NEW_PEERS = ("NGOpt", "NGOpt-nf", "OnePlusOne", "GP-BO")


@pytest.mark.parametrize("label", NEW_PEERS)
@pytest.mark.parametrize("name", ["double-integrator", "linear-motor"])
def test_a_new_peer_starts_at_the_baseline_and_stays_in_the_bounds(
        label: str, name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    if not peers.peers_available()[label]:
        pytest.skip(f"{label}: its library is not installed (the peers extra)")
    made: list[Recording] = []
    real = peers.evaluator

    def recording(ref: ProblemRef, seed: int, aborts: float = 0.0) -> Recording:
        made.append(Recording(real(ref, seed, aborts)))
        return made[-1]

    monkeypatch.setattr(peers, "evaluator", recording)
    # one and two parameters; GP-BO past its 10 initial points, so its model asks too
    trace = peers.run_peer(label, ProblemRef("machine", name), 3, (6, 12))
    (ev,) = made
    assert len(ev.asked) == 12 and len(trace["scores"]) == 12
    assert set(trace["recommended"]) == {6, 12}
    assert ev.baseline is not None and ev.asked[0] == pytest.approx(ev.baseline)
    for cand in ev.asked:
        assert set(cand) == set(ev.bounds)
        for n, v in cand.items():
            lo, hi = ev.bounds[n]
            assert lo <= v <= hi
    assert len({tuple(sorted(c.items())) for c in ev.asked}) > 6   # it moves


def test_ngopt_runs_once_per_budget_and_the_others_once() -> None:
    have = peers.peers_available()
    if not all(have[p] for p in NEW_PEERS):
        pytest.skip("nevergrad, fcmaes or scikit-optimize is not installed (the peers extra)")
    # a 1-D noisy function, 2-D game: NGOpt picks from the budget, so each budget is a run
    res: Any = bench("--quick", "--jobs", "1", "--json", "--no-ablations", "--only", "rho4",
                     "--only", "rho12")
    assert res.exit_code == 0, res.output
    probs = json.loads(res.output)["problems"]
    for name in ("rho4", "rho12"):
        for budget in ("20", "40"):
            rows = probs[name]["budgets"][budget]
            for label in NEW_PEERS:
                assert 0.0 <= rows[label]["final"] <= 1.0
                assert rows[label]["runs"] == 1
            assert rows["default"]["ratio"] is not None
    jobs = [j for j in _jobs_of(["NGOpt", "GP-BO"]) if j[1].name == "rho4"]
    assert sorted(j[3] for j in jobs if j[0] == "NGOpt") == [(20,), (40,)]
    assert [j[3] for j in jobs if j[0] == "GP-BO"] == [(20, 40)]


def _jobs_of(labels: list[str]) -> list[Any]:
    """The jobs that bench() would hand the workers, caught at run_jobs."""
    caught: list[Any] = []

    def catch(fn: Any, jobs: Any, workers: int) -> list[Any]:
        caught.extend(jobs)
        return []

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(peers, "run_jobs", catch)
        peers.bench(1, 1, (20, 40), 0, 1, [], [], labels, only=("rho4",))
    return caught
