from __future__ import annotations

import math

import numpy as np
import pytest

from carlatune.metrics import METRICS, Sample, gaussian

T = np.linspace(0.0, 2.0, 201)


def sample(y: np.ndarray, ref: float | None = 1.0, threshold: float | None = None,
           band: float = 0.02) -> Sample:
    return Sample(T, y, None if ref is None else np.full_like(y, ref), threshold, band)


def m(name: str, s: Sample) -> float:
    return METRICS[name].function(s)


def test_error_integrals_of_a_constant_error() -> None:
    y = np.full_like(T, 0.5)  # error 0.5 for 2 s
    assert m("iae", sample(y)) == pytest.approx(1.0)
    assert m("ise", sample(y)) == pytest.approx(0.5)
    assert m("itae", sample(y)) == pytest.approx(0.5 * 2.0**2 / 2)
    assert m("steady_state_error", sample(y)) == pytest.approx(0.5)


def test_first_order_step_response() -> None:
    tau = 0.2
    y = 1.0 - np.exp(-T / tau)
    assert m("rise_time", sample(y)) == pytest.approx(tau * math.log(9), abs=0.011)
    assert m("settling_time", sample(y)) == pytest.approx(-tau * math.log(0.02), abs=0.011)
    assert m("overshoot", sample(y)) == 0.0


def test_overshoot_as_a_fraction_of_the_step() -> None:
    y = np.minimum(T, 1.0) * 1.25
    assert m("overshoot", sample(y)) == pytest.approx(0.25)


def test_never_settling_is_infinite() -> None:
    y = np.sin(20 * T)
    assert m("settling_time", sample(y)) == math.inf


def test_events() -> None:
    y = (T >= 0.5).astype(float)
    assert m("first_time", sample(y, threshold=0.5)) == pytest.approx(0.5)
    assert m("time_above", sample(y, threshold=0.5)) == pytest.approx(0.75, abs=0.01)
    assert m("time_below", sample(y, threshold=0.5)) == pytest.approx(0.25, abs=0.01)
    assert m("first_time", sample(np.zeros_like(T), threshold=0.5)) == math.inf


def test_plain_statistics() -> None:
    y = T.copy()
    assert m("final", sample(y)) == 2.0
    assert m("mean", sample(y)) == pytest.approx(1.0)
    assert m("max", sample(y)) == 2.0 and m("min", sample(y)) == 0.0
    assert m("effort", sample(y, ref=None)) == pytest.approx(8 / 3, rel=1e-4)


def test_gaussian_transform_is_the_linear_motor_reward() -> None:
    assert gaussian(1.2, 1.2, 1000) == 1.0
    assert gaussian(1.25, 1.2, 1000) == pytest.approx(math.exp(-1000 * 0.05**2))
    assert gaussian(math.inf, 1.2, 1000) == 0.0


def test_threshold_metrics_refuse_a_missing_threshold() -> None:
    with pytest.raises(ValueError, match="threshold"):
        m("first_time", sample(T))
