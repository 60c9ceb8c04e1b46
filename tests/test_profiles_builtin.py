"""The built-in profiles: every one validates, drives its simulated plant and dry-runs."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from carlatune.drivers.sim.plant import builtin_plants
from click.testing import CliRunner

from carlatune.cli import main
from carlatune.derived import derivation, tractor_gains_from_slip
from carlatune.errors import UsageError
from carlatune.journal import read_journal
from carlatune.profile import load_profile
from carlatune.profile.load import builtin_names
from carlatune.session import DRY_RUN, execute, plan
from carlatune.trial import written_values

MACHINE_PROFILES = ["linear-motor", "linear-motor-position", "tractor", "tractor-pid",
                    "wire-winder", "wire-winder-round", "reservoirs", "double-integrator",
                    "dc-motor", "fopdt-pid"]
SIM_PROFILES = [n for n in builtin_names() if load_profile(n).driver_kind == "sim"]


def test_every_machine_of_the_issue_has_a_profile() -> None:
    assert set(MACHINE_PROFILES) <= set(SIM_PROFILES)
    # and every shipped plant is tuned by at least one of them
    assert {load_profile(n).machine for n in SIM_PROFILES} >= set(builtin_plants())


@pytest.mark.parametrize("name", SIM_PROFILES)
def test_profile_drives_its_own_plant(name: str) -> None:
    profile = load_profile(name)
    assert profile.driver_config["plant"] == profile.machine
    assert profile.name == name and profile.description


def test_cli_validates_every_builtin_profile() -> None:
    files = [str(load_profile(n).source) for n in SIM_PROFILES]
    result = CliRunner().invoke(main, ["profiles", "validate", *files])
    assert result.exit_code == 0, result.output
    assert result.output.count(": ok") == len(files)


@pytest.mark.parametrize("name", SIM_PROFILES)
def test_dry_run_of_a_few_trials(name: str, tmp_path: Path) -> None:
    p = plan(name, mode=DRY_RUN, trials=3, seed=1, out=tmp_path / "run")
    summary = execute(p)
    assert summary.trials == 3 and summary.failed == 0 and summary.restored
    records = read_journal(tmp_path / "run" / "journal.jsonl")
    kinds = [r["kind"] for r in records]
    assert kinds[:5] == ["before", "baseline", "learn", "learn", "learn"] and "verify" in kinds
    for r in records:
        if r["kind"] not in ("before", "restore"):
            assert r["status"] == "ok", (name, r["error"])
            assert math.isfinite(r["measured_reward"])
            for key, value in p.profile.bounds.items():
                assert value[0] <= r["candidate"][key] <= value[1]
    assert (tmp_path / "run" / "gains.yaml").is_file()


def test_tractor_writes_the_eq_6_14_gains_of_its_slip() -> None:
    profile = load_profile("tractor")
    written = written_values(profile, {"slip": 0.6})
    expected = tractor_gains_from_slip(0.6, kd_eq=5.0, speed=2.0, wheelbase=2.5)
    assert written["slip"] == 0.6
    for k in ("kp", "kd", "ki"):
        assert written[k] == pytest.approx(expected[k], rel=1e-12)
    # a larger slip factor asks for a stiffer loop: more proportional and integral gain
    more = written_values(profile, {"slip": 0.9})
    assert more["kp"] > written["kp"] and more["ki"] > written["ki"]
    assert more["kd"] == pytest.approx(written["kd"])


def test_slip_derivation_names_a_bad_option() -> None:
    fn = derivation("tractor-slip-gains")
    with pytest.raises(UsageError, match="kd_eqq"):
        fn({"slip": 0.6}, {"kd_eqq": 5.0})
    with pytest.raises(UsageError, match="'slip'"):
        fn({"kp": 0.6}, {})
    with pytest.raises(UsageError, match="slip must be a positive"):
        fn({"slip": -1.0}, {})


def test_machine_profiles_use_the_default_learner_unless_measured_otherwise() -> None:
    # docs/performance.md, Machines: the default measured better on every machine but the
    # DC motor (both meet its criterion); ESCARLA's reservoirs keep ESCARLA
    kept = {"dc-motor": "carla", "reservoirs": "escarla"}
    for name in MACHINE_PROFILES:
        assert load_profile(name).learner.type == kept.get(name, "carla-budget"), name


@pytest.mark.parametrize("name", ["wire-winder", "wire-winder-round"])
def test_wire_winder_exploration_does_not_narrow_over_the_budget(name: str,
                                                                 tmp_path: Path) -> None:
    from carlatune.learners.budget import BudgetCARLA

    p = plan(name, mode=DRY_RUN, trials=60, seed=2, out=tmp_path / "run")
    learner = p.learner
    assert isinstance(learner, BudgetCARLA)
    start = learner.spread_now()
    for _ in range(40):
        cand = learner.ask()
        learner.tell(cand, -abs(cand["left_turn"] - 50.0) - abs(cand["right_turn"] - 50.0))
    # the round bobbin's optimum drifts: a schedule would narrow the spread to its end value
    # by a quarter of the budget and stop following it
    assert learner.spread_now() == start == pytest.approx(0.03)


def test_the_pid_loop_templates_rehearse_the_trial_of_their_simulated_drive() -> None:
    sim = load_profile("pid-loop-sim")
    assert sim.driver_config["plant"] == "process"
    for name in ("pid-loop", "pid-loop-can"):
        template = load_profile(name)
        assert template.machine == "pid-loop-sim" and template.trial.start is None
        assert template.parameters == sim.parameters and template.trial == sim.trial
        assert template.reward == sim.reward and template.stop == sim.stop
        assert {n: s for n, s in template.signals.items() if n != "sp"} == \
            {n: s for n, s in sim.signals.items() if n != "sp"}
        # the reward is carlatune's, from recorded signals: no plant-computed cost
        assert {t.signal for t in template.reward.terms} <= {"pv", "u"}
    assert load_profile("pid-loop").signals["sp"].read == "sp"
    can = load_profile("pid-loop-can")
    # a CAN command cannot be read back: the drive's working set-point is recorded, and
    # the set-point put back at the end is the profile's
    assert can.signals["sp"].read == "sp_active" and can.safety.restore == {"sp": 50.0}


@pytest.mark.parametrize("name", ["pid-loop", "pid-loop-can"])
def test_a_plain_dry_run_of_a_template_runs_on_its_simulated_drive(name: str,
                                                                   tmp_path: Path) -> None:
    import json

    out = tmp_path / "run"
    result = CliRunner().invoke(main, ["dry-run", name, "--trials", "3", "--quiet",
                                       "--out", str(out)])
    assert result.exit_code == 0, result.output
    records = read_journal(out / "journal.jsonl")
    assert [r["kind"] for r in records] == ["before", "baseline", "learn", "learn", "learn",
                                            "verify", "restore"]
    assert all(r["status"] == "ok" for r in records if r["kind"] != "before")
    # the drive's settings before the run were read (from the simulated drive) and put back
    assert dict(records[0]["values"]) == {"kp": 1.0, "ki": 0.1, "kd": 0.0, "sp": 50.0}
    meta = json.loads((out / "meta.json").read_text())
    assert meta["files"]["machine"]["original"].endswith("pid-loop-sim.yaml")
