"""The tuning rules: their formulas against their sources' worked numbers, the gains of an
identified model against the rule on the true model, clipping to a profile's bounds, and
the predicted criterion of each rule's gains on the profile's own trial."""

from __future__ import annotations

import math

import pytest

from carlatune.identify.fit import identify
from carlatune.identify.predict import best_rule, in_form, predict, rule_results
from carlatune.identify.rules import RULES, Gains, apply_rule
from carlatune.process_model import ProcessModel, parse_model
from carlatune.profile import load_profile
from tests.identify_data import closed_loop
from tests.test_identify_fit import LOOPS

TANK = {"K": 2.0, "T1": 5.0, "T2": 1.0, "L": 0.5}


def test_simc_on_the_tank_gives_the_checked_parallel_gains() -> None:
    # Skogestad 2003, series PID for a SOPDT model, tau_c = theta; in parallel form
    gains = apply_rule("simc", "sopdt", TANK)
    assert (gains.Kc, gains.Ti, gains.Td, gains.form) == (2.5, 4.0, 1.0, "series")
    assert gains.parallel() == pytest.approx({"kp": 3.125, "ki": 0.625, "kd": 2.5})


def test_simc_fopdt_and_integrating() -> None:
    # tau_I = min(T, 4 (tau_c + L)): the lag when it is the shorter
    fopdt = apply_rule("simc", "fopdt", {"K": 2.0, "T": 3.0, "L": 1.0})
    assert (fopdt.Kc, fopdt.Ti, fopdt.Td) == (0.75, 3.0, 0.0)
    integrating = apply_rule("simc", "integrating", {"K": 0.05, "L": 2.0})
    assert integrating.Kc == pytest.approx(1 / (0.05 * 4.0))
    assert integrating.Ti == 16.0


def test_amigo_pi_and_pid() -> None:
    # Astrom and Hagglund 2004 (PI), 2006 (PID), for K 1, T 1, L 1: tau = L/(L+T) = 0.5
    pi = apply_rule("amigo-pi", "fopdt", {"K": 1.0, "T": 1.0, "L": 1.0})
    assert pi.Kc == pytest.approx(0.15 + (0.35 - 0.25) * 1.0)
    assert pi.Ti == pytest.approx(0.35 + 13.0 / 20.0)
    pid = apply_rule("amigo-pid", "fopdt", {"K": 1.0, "T": 1.0, "L": 1.0})
    assert (pid.Kc, pid.Ti, pid.Td) == pytest.approx((0.65, 1.2 / 1.1, 0.5 / 1.3))
    assert pid.parallel() == pytest.approx({"kp": 0.65, "ki": 0.65 * 1.1 / 1.2,
                                            "kd": 0.65 * 0.5 / 1.3})


def test_lambda_fopdt_and_sopdt() -> None:
    pi = apply_rule("lambda", "fopdt", {"K": 2.0, "T": 5.0, "L": 0.5})
    assert (pi.Kc, pi.Ti) == pytest.approx((5.0 / (2.0 * 5.5), 5.0))
    pid = apply_rule("lambda", "sopdt", TANK)
    assert (pid.Kc, pid.Ti, pid.Td) == pytest.approx((6.0 / (2.0 * 5.5), 6.0, 5.0 / 6.0))


def test_a_model_with_no_dead_time_takes_half_a_sample_period() -> None:
    gains = apply_rule("simc", "fopdt", {"K": 2.0, "T": 5.0, "L": 0.0}, min_delay=0.1)
    assert gains.Kc == pytest.approx(5.0 / (2.0 * 0.2))
    assert "L taken as 0.1 s" in gains.note
    with pytest.raises(ValueError, match="dead time"):
        apply_rule("simc", "fopdt", {"K": 2.0, "T": 5.0, "L": 0.0})


def test_forms() -> None:
    parallel = Gains("x", 2.0, 4.0, 1.0, "series").parallel()
    series = in_form(parallel, "series")
    assert series == pytest.approx({"kp": 2.0, "ki": 0.25, "kd": 1.0})
    assert in_form(parallel, "ideal") == pytest.approx({"kp": 2.5, "ki": 0.2, "kd": 0.8})
    assert in_form({"kp": 1.0, "ki": 1.0, "kd": 1.0}, "series") is None  # complex zeros


def _rule_errors(loop: str, seed: int) -> dict[str, float]:
    """rule -> the largest relative error of its parallel gains on the identified model
    against the same rule on the true model (a 10 % step, noise 0.05 % as the served
    plant's)."""
    kind, true, gains = LOOPS[loop]
    fit = identify(closed_loop(kind, true, gains, step=10.0, noise=0.05, seed=seed)).best
    assert fit.kind == kind
    out = {}
    for rule in RULES:
        want = apply_rule(rule, kind, true).parallel()
        got = apply_rule(rule, kind, fit.process).parallel()
        out[rule] = max(abs(got[n] / v - 1) if v else abs(got[n]) for n, v in want.items())
    return out


@pytest.mark.parametrize("loop", ["fopdt lag-dominant", "fopdt delay-dominant",
                                  "integrating"])
def test_rules_on_the_identified_model_within_10_percent_of_the_true_models(loop: str
                                                                            ) -> None:
    for seed in (1, 2, 3):
        errors = _rule_errors(loop, seed)
        assert max(errors.values()) < 0.10, errors


def test_simc_on_an_identified_sopdt_within_10_percent_in_the_median() -> None:
    """SIMC's PID for a SOPDT loop has ``ki = T1 / (8 K L^2)`` when ``8 L < T1``: twice the
    dead time's relative error, and a SOPDT fit's dead time trades against its second lag
    (known to about 4 % here). Over seeds: within 10 % in the median, 20 % at worst."""
    errors = sorted(_rule_errors("sopdt", seed)["simc"] for seed in range(1, 8))
    assert errors[len(errors) // 2] < 0.10, errors
    assert errors[-1] < 0.20, errors


def test_rule_gains_are_clipped_to_the_profiles_bounds_and_said_so() -> None:
    profile = load_profile("pid-loop")       # kp 0.2..5, ki 0..1, kd 0..3
    model = parse_model("fopdt:K=0.5,T=20,L=1")
    simc = {r.rule: r for r in rule_results(profile, model)}["simc"]
    # Kc = 20 / (0.5 * 2) = 20, Ti = min(20, 8) = 8
    assert simc.parallel == pytest.approx({"kp": 20.0, "ki": 2.5, "kd": 0.0})
    assert simc.candidate == pytest.approx({"kp": 5.0, "ki": 1.0, "kd": 0.0})
    assert {k: pytest.approx(v) for k, v in simc.clipped.items()} == {"kp": (20.0, 5.0),
                                                                      "ki": (2.5, 1.0)}


def test_each_rule_is_predicted_on_the_profiles_trial() -> None:
    profile = load_profile("pid-loop")
    model = parse_model("sopdt:" + ",".join(f"{k}={v}" for k, v in TANK.items()))
    results = {r.rule: r for r in rule_results(profile, model)}
    assert set(results) == set(RULES)
    baseline = predict(profile, model, profile.baseline)
    assert baseline.status == "ok" and baseline.reward is not None
    for r in results.values():
        assert r.prediction is not None and r.prediction.status == "ok"
        assert r.prediction.reward is not None
        # the profile's reward terms, as a trial scores them
        assert set(r.prediction.metrics) == {"iae(pv)", "overshoot(pv)", "effort(u)"}
    simc = results["simc"].prediction
    assert simc is not None and simc.reward is not None
    assert simc.reward > baseline.reward
    # the tank's numbers: the baseline's error twice the tight rule's
    assert simc.metrics["iae(pv)"] < 0.6 * baseline.metrics["iae(pv)"]
    assert best_rule(list(results.values())).rule == "simc"
    assert best_rule(list(results.values()), "amigo").rule in ("amigo-pi", "amigo-pid")


def test_the_prediction_is_a_dry_run_trial_with_those_gains() -> None:
    """Predicted = what the dry run on the model measures for the same gains, noise
    aside."""
    from carlatune.drivers.sim.driver import SimDriver

    from carlatune.process_model import plant_config
    from carlatune.trial import run_trial, written_values

    profile = load_profile("pid-loop")
    model = ProcessModel("fopdt", {"K": 2.0, "T": 5.0, "L": 0.5})
    candidate = {"kp": 2.0, "ki": 0.4, "kd": 0.0}
    predicted = predict(profile, model, candidate)
    driver = SimDriver.from_config(plant_config(model, profile),
                                   base_dir=profile.source.parent, seed=5)
    with driver:
        run_trial(driver, profile, written_values(profile, profile.baseline))
        measured = run_trial(driver, profile, written_values(profile, candidate),
                             written_values(profile, profile.baseline))
    assert measured.reward is not None and predicted.reward is not None
    assert math.isclose(measured.reward, predicted.reward, rel_tol=1e-3)
