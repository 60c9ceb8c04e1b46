"""``carlatune bench machines``: the mechanism, on a smoke-test budget (convergence claims
live in the benchmark's own tables, docs/performance.md)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from carlatune.bench.machines import CASES, aggregate, corner, run_case, variant
from carlatune.cli import main
from carlatune.profile.load import builtin_names


def invoke(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, ["bench", "machines", *args])
    return r.exit_code, r.stdout, r.stderr


def test_every_builtin_sim_profile_is_benchmarked() -> None:
    from carlatune.profile import load_profile

    sims = {n for n in builtin_names() if load_profile(n).driver_kind == "sim"}
    assert sims == set(CASES)


def test_quick_json_for_one_machine() -> None:
    code, out, err = invoke("--quick", "--only", "double-integrator", "--jobs", "1", "--json")
    assert code == 0, err
    doc = json.loads(out)
    res = doc["machines"]["double-integrator"]
    assert set(doc["machines"]) == {"double-integrator"}
    assert res["seeds"] == 2 and res["trials"] == CASES["double-integrator"].quick_trials
    assert [r["seed"] for r in res["runs"]] == [0, 1]
    # the LQR reference of eq 7.1/7.2 (docs/machines/double-integrator.md)
    assert res["scores"]["LQR cost"]["median"] == pytest.approx(29.2931, abs=1e-3)
    ratio = res["scores"][f"cost / LQR @{res['trials']}"]
    assert ratio["q1"] <= ratio["median"] <= ratio["q3"] and ratio["q1"] >= 1.0 - 1e-6


def test_table_output_and_two_workers() -> None:
    code, out, err = invoke("--quick", "--only", "linear-motor", "--only", "dc-motor",
                            "--seeds", "2", "--trials", "12")
    assert code == 0, err
    assert "linear-motor: 2 seeds x 12 trials" in out and "dc-motor: 2 seeds x 12" in out
    assert "high rewards 1-12" in out and "on 2 worker process(es)" in out


def test_unknown_machine_is_one_clear_error() -> None:
    code, _, err = invoke("--only", "linear-motr")
    assert code == 2
    assert "linear-motr" in err and "linear-motor" in err and "Traceback" not in err


def test_run_is_deterministic_for_a_seed() -> None:
    a = run_case("linear-motor", 3, 15)
    b = run_case("linear-motor", 3, 15)
    assert a["scores"] == b["scores"]
    assert 0.5 < float(a["scores"]["optimal stroke"]) < 0.7
    c = run_case("linear-motor", 4, 15)
    assert c["scores"]["optimal stroke"] != a["scores"]["optimal stroke"]  # another day


def test_fopdt_scores_the_classical_rules_on_the_profile_reward() -> None:
    scores = run_case("fopdt-pid", 0, 3)["scores"]
    # SIMC's PI is the better of the two rules on IAE + overshoot for this process
    assert float(scores["reward, SIMC"]) > float(scores["reward, Ziegler-Nichols"])
    assert scores["tuned beats SIMC"] in ("yes", "no")


def test_aggregate_numbers_and_categories() -> None:
    runs = [{"scores": {"x": float(v), "where": w}}
            for v, w in zip(range(1, 6), ["a", "b", "a", "a", "b"], strict=True)]
    runs.append({"scores": {"x": float("nan")}})
    agg = aggregate(runs)
    assert agg["x"] == {"median": 3.0, "q1": 2.0, "q3": 4.0, "n": 5}
    assert agg["where"] == {"counts": {"a": 3, "b": 2}, "n": 5}


@pytest.mark.parametrize(("t1", "t2", "expected"), [
    (0.05, 0.9, "(0,1)"), (0.95, 0.1, "(1,0)"), (1.0, 1.0, "(1,1)"), (0.1, 0.0, "(0,0)"),
    (0.5, 0.9, "interior"), (0.75, 0.75, "interior")])
def test_corner_of_a_joint_action(t1: float, t2: float, expected: str) -> None:
    assert corner({"target1": t1, "target2": t2}) == expected


def _phase(k: int, t1: float, t2: float) -> dict[str, object]:
    return {"phase": k, "action": {"target1": t1, "target2": t2}, "average_reward": -5.0,
            "trials": 100, "converged": True}


@pytest.mark.parametrize(("phases", "expected"), [
    ([(0.02, 0.97), (0.99, 0.1)], "yes"),
    ([(0.9, 0.05), (0.1, 0.85)], "yes"),
    ([(0.02, 0.97), (0.05, 0.9)], "no"),    # the same equilibrium twice
    ([(0.35, 0.97), (0.99, 0.1)], "no"),    # phase 1 short of its corner
    ([(0.02, 0.97)], "no"),                 # the run ended before phase 2
])
def test_reservoir_score_wants_one_equilibrium_per_phase(
        phases: list[tuple[float, float]], expected: str) -> None:
    from carlatune.drivers.sim.reservoirs import Reservoirs

    from carlatune.bench.machines import Observed
    from carlatune.profile import load_profile

    obs = Observed(seed=0)
    obs.phases = [_phase(k, t1, t2) for k, (t1, t2) in enumerate(phases, start=1)]
    case = CASES["reservoirs"]
    scores = case.summarize(load_profile("reservoirs"), Reservoirs(), obs, 10)
    assert scores["one equilibrium per phase"] == expected
    assert scores["phase 1: where"] == corner(obs.phases[0]["action"])


def test_variant_replaces_only_the_learner(tmp_path: Path) -> None:
    from carlatune.profile import load_profile

    path = variant("dc-motor", {"type": "carla-budget", "options": {"spread_end": 0.01}},
                   tmp_path)
    own, varied = load_profile("dc-motor"), load_profile(path)
    assert path.name == "dc-motor.yaml" and varied.name == own.name
    assert varied.learner.type == "carla-budget"
    assert varied.learner.options == {"spread_end": 0.01}
    assert varied.parameters == own.parameters and varied.reward == own.reward


def test_learner_override_runs_every_selected_machine_with_it() -> None:
    code, out, err = invoke("--quick", "--only", "dc-motor", "--jobs", "1", "--json",
                            "--learner", "carla-budget", "--learner-options",
                            '{"spread_end": 0.01}')
    assert code == 0, err
    doc = json.loads(out)
    assert doc["settings"]["learner"] == {"type": "carla-budget",
                                          "options": {"spread_end": 0.01}}
    own = run_case("dc-motor", 0, CASES["dc-motor"].quick_trials)["scores"]
    varied = doc["machines"]["dc-motor"]["runs"][0]["scores"]
    assert varied["LQR cost"] == own["LQR cost"]  # the same plant ...
    assert (varied["k1"], varied["k2"]) != (own["k1"], own["k2"])  # ... another learner


def test_plant_options_vary_the_plant_and_keep_the_learner() -> None:
    code, out, err = invoke("--quick", "--only", "fopdt-pid", "--jobs", "1", "--json",
                            "--plant-options", '{"dead_time": 4.0}')
    assert code == 0, err
    doc = json.loads(out)
    assert doc["settings"]["plant_options"] == {"dead_time": 4.0}
    own = run_case("fopdt-pid", 0, CASES["fopdt-pid"].quick_trials)["scores"]
    varied = doc["machines"]["fopdt-pid"]["runs"][0]["scores"]
    # the references are computed on the varied plant: with a longer dead time the SIMC
    # tuning of that plant scores worse than the profile's plant's
    assert varied["reward, SIMC"] < own["reward, SIMC"]


def test_tractor_reference_is_driven_on_the_varied_plant() -> None:
    # the best fixed slip is searched on the plant with the run's options, not the profile's
    code, out, err = invoke("--quick", "--only", "tractor", "--jobs", "1", "--json",
                            "--seeds", "1", "--plant-options", '{"steer_lag": 0.3}')
    assert code == 0, err
    varied = json.loads(out)["machines"]["tractor"]["runs"][0]["scores"]
    own = run_case("tractor", 0, CASES["tractor"].quick_trials)["scores"]
    key = "area per turn, best fixed slip (m^2)"
    assert varied[key] != own[key]
    assert varied["area per turn, true slip held (m^2)"] != \
        own["area per turn, true slip held (m^2)"]


@pytest.mark.parametrize(("args", "culprit"), [
    (["--learner", "carla-bdget"], "carla-bdget"),
    (["--learner", "carla-budget", "--learner-options", '{"sprd": 1}'], "sprd"),
    (["--learner", "carla-budget", "--learner-options", "{spread"], "not JSON"),
    (["--learner", "carla-budget", "--learner-options", "[1]"], "JSON object"),
    (["--learner-options", "{}"], "needs --learner"),
    (["--plant-options", '{"dead_tim": 4}'], "dead_tim"),
    (["--plant-options", "[1]"], "JSON object")])
def test_bad_learner_override_is_one_clear_error(args: list[str], culprit: str) -> None:
    code, _, err = invoke("--quick", "--only", "fopdt-pid", "--jobs", "1", *args)
    assert code == 2, err
    assert culprit in err and "Traceback" not in err
    # the variant is a temporary copy: the line names the profile, not the copy's path
    assert "carlatune-variants" not in err and len(err.strip().splitlines()) == 1


def test_wire_winder_band_is_half_the_plants_wire_on_the_true_edges() -> None:
    from carlatune.drivers.sim.wire_winder import WireWinder

    from carlatune.bench.machines import Observed, _wire_winder
    from carlatune.profile import load_profile

    plant = WireWinder(wire=1.0)
    opt = plant.optimal_turns(0.0)
    obs = Observed()
    # 3 settling trials are not scored; then edges of 0.4 and 0.6 mm (inside half of a 1 mm
    # wire, outside it) with a noisy dp that would say otherwise
    for k, edge in enumerate([5.0, 5.0, 5.0, 0.4, 0.6, -0.4, -0.6, 0.45, 0.9]):
        obs.candidates.append({"left_turn": opt[0] + 0.1, "right_turn": opt[1] - 0.2})
        obs.readings.append({"edge_left": edge, "edge_right": -edge, "layer": 2.0 * k,
                             "dp_left": 0.0, "dp_right": 0.0})
    scores = _wire_winder(load_profile("wire-winder"), plant, obs, 9)
    assert scores["in +-0.5 mm, left (trials 4-9)"] == pytest.approx(3 / 6)
    assert scores["in +-0.5 mm, right (trials 4-9)"] == pytest.approx(3 / 6)
    assert scores["in +-1 mm, left (trials 4-9)"] == pytest.approx(1.0)
    assert scores["turn - optimum, left (mm, median)"] == pytest.approx(0.1)
    assert scores["|turn - optimum|, right (mm, median)"] == pytest.approx(0.2)


def test_reservoir_phases_summary_counts_pairs_of_phases() -> None:
    from carlatune.bench.reservoir_phases import summary

    def ph(k: int, where: str) -> dict[str, object]:
        return {"phase": k, "trials": 100 * k, "converged": k == 1, "where": where,
                "target1": 0.0, "target2": 1.0, "mean cost": 4.0 + k}

    runs = [[ph(1, "(0,1)"), ph(2, "(1,0)")], [ph(1, "(1,0)"), ph(2, "(1,0)")],
            [ph(1, "interior")]]
    s = summary(runs)
    assert s["one equilibrium per phase"] == 1
    assert s["phase 1"]["where"] == {"(0,1)": 1, "(1,0)": 1, "interior": 1}
    assert s["phase 2"]["where"] == {"(1,0)": 2}
    assert s["phase 1"]["converged"] == 3 and s["phase 2"]["converged"] == 0
    assert s["pairs"] == {"(0,1) then (1,0)": 1, "(1,0) then (1,0)": 1, "interior": 1}


def test_reservoir_phases_command_runs_the_profile() -> None:
    from carlatune.bench.reservoir_phases import main

    r = CliRunner().invoke(main, ["--seeds", "1", "--trials", "40", "--jobs", "1", "--json"])
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)
    # 40 trials end no phase of the profile (at most 5000 each): nothing found, said so
    assert res["runs"] == 1 and res["per run"] == [[]]
    assert res["one equilibrium per phase"] == 0
