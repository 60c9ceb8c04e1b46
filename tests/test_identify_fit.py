"""Fitting FOPDT, SOPDT and integrating models to recorded experiments: the parameters
recovered from a 10 % set-point step with the drive's own PID running (the closed-loop
case: u recorded, pv fitted on u), the choice between the models, and the records refused."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from carlatune.identify.fit import fit_model, identify
from carlatune.identify.record import BadData, Record, noise_of
from carlatune.identify.response import response
from tests.identify_data import closed_loop, open_loop

#: (model, true parameters, the drive's gains during the step)
LOOPS = {
    "fopdt lag-dominant": ("fopdt", {"K": 2.0, "T": 10.0, "L": 1.0},
                           {"kp": 1.0, "ki": 0.1, "kd": 0.0}),
    "fopdt delay-dominant": ("fopdt", {"K": 1.5, "T": 2.0, "L": 5.0},
                             {"kp": 0.3, "ki": 0.06, "kd": 0.0}),
    "sopdt": ("sopdt", {"K": 2.0, "T1": 5.0, "T2": 1.0, "L": 0.5},
              {"kp": 1.0, "ki": 0.1, "kd": 0.0}),
    "integrating": ("integrating", {"K": 0.05, "L": 2.0},
                    {"kp": 2.0, "ki": 0.02, "kd": 0.0}),
}


@pytest.mark.parametrize("loop", list(LOOPS))
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_closed_loop_step_recovers_the_model_within_15_percent(loop: str, seed: int
                                                                 ) -> None:
    kind, true, gains = LOOPS[loop]
    # a 10 % step of a 0-100 % loop, the measurement's noise 0.1 % (1 % of the step)
    record = closed_loop(kind, true, gains, step=10.0, noise=0.1, seed=seed)
    found = identify(record)
    assert found.chosen == kind
    fit = found.best
    for name, value in true.items():
        assert fit.process[name] == pytest.approx(value, rel=0.15), (name, fit.process)
    # the fit's error is the noise's: nothing of the response is left in it
    assert fit.rms == pytest.approx(0.1, rel=0.2)
    assert fit.fraction == pytest.approx(fit.rms / 10.0)
    for name in true:
        assert 0 < fit.errors[name] < 0.15 * true[name]


def test_an_open_loop_output_bump_recovers_the_model() -> None:
    record = open_loop("fopdt", {"K": 2.0, "T": 8.0, "L": 1.5}, bump=5.0, noise=0.1)
    fit = fit_model("fopdt", record)
    assert fit.process == pytest.approx({"K": 2.0, "T": 8.0, "L": 1.5}, rel=0.05)


def test_uncertainty_grows_with_the_noise() -> None:
    kind, true, gains = LOOPS["fopdt lag-dominant"]
    quiet = fit_model(kind, closed_loop(kind, true, gains, noise=0.05))
    loud = fit_model(kind, closed_loop(kind, true, gains, noise=0.5))
    for name in true:
        assert loud.errors[name] > 3 * quiet.errors[name]


def test_a_second_lag_of_nothing_is_not_chosen() -> None:
    """The SOPDT model fits a FOPDT loop's record at least as well (it contains it); the
    criterion's penalty for its extra parameter keeps the FOPDT."""
    kind, true, gains = LOOPS["fopdt lag-dominant"]
    found = identify(closed_loop(kind, true, gains))
    assert found.fits["sopdt"].rms <= found.fits["fopdt"].rms * 1.02
    assert found.chosen == "fopdt"
    assert found.fits["fopdt"].bic < found.fits["sopdt"].bic


def test_the_fitted_response_is_the_models_on_the_recorded_u() -> None:
    kind, true, gains = LOOPS["sopdt"]
    record = closed_loop(kind, true, gains, noise=0.0)
    fit = fit_model(kind, record)
    p = fit.parameters
    again = response(kind, [p[k] for k in ("K", "T1", "T2", "L")], record.t, record.u,
                     pv0=p["pv0"], u0=float(record.u[0]), jumps=record.jumps)
    assert np.allclose(fit.fitted, again)
    # and, noise-free, it is the plant's own response to within a hundredth of the step
    assert np.max(np.abs(fit.fitted - record.pv)) < 0.1


# -- records refused ---------------------------------------------------------------------------
def _loop(**kwargs: Any) -> Record:
    kind, true, gains = LOOPS["fopdt lag-dominant"]
    return closed_loop(kind, true, gains, **kwargs)


def test_no_response_is_refused() -> None:
    record = _loop()
    flat = dataclasses.replace(record, pv=np.full_like(record.pv, 50.0))
    with pytest.raises(BadData, match=r"no response: pv.s level changed by 0 "):
        identify(flat)


def test_a_controller_output_that_never_moves_is_refused() -> None:
    record = _loop()
    with pytest.raises(BadData, match="controller output did not move"):
        identify(dataclasses.replace(record, u=np.full_like(record.u, 25.0)))


def test_noise_larger_than_the_step_is_refused() -> None:
    record = _loop(step=1.0, noise=1.0)
    assert noise_of(record.pv) == pytest.approx(1.0, rel=0.25)
    with pytest.raises(BadData, match=r"noise on pv .* is larger than the step's response"):
        identify(record)


def test_an_output_at_its_limit_is_refused() -> None:
    """A step the output cannot follow: u sits at 100 % while pv climbs."""
    kind, true, _ = LOOPS["fopdt lag-dominant"]
    record = closed_loop(kind, true, {"kp": 20.0, "ki": 1.0, "kd": 0.0}, step=30.0)
    assert record.u.max() == 100.0
    with pytest.raises(BadData, match=r"controller output u sat at its high limit 100 for "
                                      r"\d+ samples \(from t = 2.2 s\)"):
        identify(record)


def test_a_process_value_at_the_end_of_its_range_is_refused() -> None:
    record = _loop()
    capped = dataclasses.replace(record, pv=np.minimum(record.pv, 58.0),
                                 pv_limits=(0.0, 58.0))
    with pytest.raises(BadData, match="process value pv sat at its high limit 58"):
        identify(capped)


def test_a_record_too_short_for_the_dead_time_is_refused() -> None:
    kind, true, gains = LOOPS["fopdt delay-dominant"]
    record = closed_loop(kind, true, gains, duration=16.0)
    with pytest.raises(BadData, match=r"too short for the dead time: 13\.8 s after the output "
                                      "first moved"):
        identify(record, kinds=("fopdt",))


def test_too_few_samples_are_refused() -> None:
    record = _loop(duration=3.0)
    with pytest.raises(BadData, match="16 samples; a fit needs at least 20"):
        identify(record)


def test_a_loop_not_at_rest_before_the_step_is_refused() -> None:
    """The record of a loop still answering an earlier step: pv and u drifting before the
    step, which a fit from rest would take for part of its response."""
    kind, true, gains = LOOPS["fopdt lag-dominant"]
    early = closed_loop(kind, true, gains, at=2.0, duration=80.0)
    # start the record 6 s after an earlier step, 8 s before the one it is of
    cut = early.t >= 6.0
    late = Record(early.t[cut] - 6.0, early.u[cut], early.pv[cut], step=10.0, jumps=(8.0,))
    with pytest.raises(BadData, match="not at rest before the step: the controller output u "
                                      "moved by"):
        identify(late)
