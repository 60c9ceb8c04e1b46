"""A slow link: samples are stamped with the time they were read, the metrics use those
times, and a sampling that falls ``safety.sample_lag`` sample periods behind its schedule
stops the trial, failed, with the rate it managed."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from carlatune.errors import ProfileError
from carlatune.profile import Profile, parse_profile
from carlatune.trial import run_trial, score
from tests.modbus_proxy import ModbusProxy
from tests.served import journal, profile_copy, run, serving
from tests.served_machine import edit, held, set_stroke
from tests.test_safety import Recording
from tests.toy_plant import free_port
from tests.toys import LAG_PROFILE

AT_10_HZ = LAG_PROFILE.replace("sample_rate: 50", "sample_rate: 10")


def profile(text: str = AT_10_HZ, **safety: object) -> Profile:
    lines = "".join(f"\n  {k}: {'null' if v is None else v}" for k, v in safety.items())
    return parse_profile(text.replace("stop:", f"safety:{lines}\nstop:") if safety else text,
                         source=Path("lag.yaml"))


def test_readings_on_time_keep_the_grid_and_late_ones_their_own_times() -> None:
    prof = profile()
    with Recording() as d:  # a simulated plant: every reading exactly on the grid
        on_time = run_trial(d, prof, {"kp": 1.0})
    t = on_time.signals["t"]
    assert on_time.status == "ok"
    assert list(t) == [k * (1 / 10) for k in range(len(t))]  # the grid, exactly
    with Recording(read_takes=0.05) as d:  # half a period each: late, still on schedule
        late = run_trial(d, prof, {"kp": 1.0})
    t = late.signals["t"]
    assert late.status == "ok"
    # halfway between asking and the answer
    assert np.allclose(t, np.arange(len(t)) / 10 + 0.025, atol=1e-9)
    # the metrics integrate over the times the readings were taken
    assert late.reward is not None
    assert late.reward == pytest.approx(score(prof, late.signals)[0])
    stretched = {**late.signals, "t": 2 * t}
    assert score(prof, stretched)[0] == pytest.approx(2 * late.reward)


def test_a_sampling_too_slow_for_the_rate_fails_the_trial_with_the_rate_it_managed() -> None:
    with Recording(read_takes=0.31) as d:
        result = run_trial(d, profile(), {"kp": 1.0})
    assert result.status == "failed" and not result.link_failed
    assert result.error == ("sampling fell behind: 0.31 s per sample at 10 Hz (5 samples in "
                            "1.55 s; safety.sample_lag allows 10 sample periods behind the "
                            "schedule)")
    # stopped where the fifth sample was more than 10 periods (1 s) late
    assert np.allclose(result.signals["t"], [0.155, 0.465, 0.775, 1.085, 1.395])
    with Recording(read_takes=0.31) as d:
        # 5 periods: the second reading, 0.52 s after its time, is too late
        assert run_trial(d, profile(sample_lag=5), {"kp": 1.0}).signals["t"].size == 2
    with Recording(read_takes=0.31) as d:  # no limit: on to the plant's done flag
        whole = run_trial(d, profile(sample_lag=None), {"kp": 1.0})
    assert whole.status == "ok" and whole.signals["t"].size == 7
    assert whole.signals["done"][-1] == 1.0


def test_sample_lag_is_a_positive_number_of_periods() -> None:
    assert profile().safety.sample_lag == 10.0
    for bad, why in (("0", "0 must be greater than 0"), ("-1", "-1 must be greater than 0"),
                     ("fast", "expected a number")):
        with pytest.raises(ProfileError, match=rf"lag.yaml:\d+: safety.sample_lag: {why}"):
            profile(sample_lag=bad)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_replies_delayed_by_0_3_s_fail_the_trial_and_the_values_go_back(tmp_path: Path
                                                                        ) -> None:
    port = free_port()
    url = f"tcp://127.0.0.1:{port}"
    with serving("linear-motor", "--modbus", url, log=tmp_path / "serve.log"), \
            ModbusProxy(("127.0.0.1", port), delay=0.3) as slow:
        set_stroke(url, 0.7)
        p = edit(profile_copy("linear-motor-modbus", tmp_path, url=slow.url),
                 stroke={"baseline": 0.5})
        out = run("run", str(p), "--yes", "--quiet", "--out", str(tmp_path / "run"))
        assert held(url) == {"stroke": 0.7, "start": 0.0}
        assert slow.replies > 0
    assert out.returncode == 5, out.stderr
    lines = journal(tmp_path / "run")
    assert [r["kind"] for r in lines][:2] == ["before", "baseline"]
    baseline = lines[1]
    assert baseline["status"] == "failed"
    found = re.match(r"sampling fell behind: ([0-9.]+) s per sample at 25 Hz \((\d+) "
                     r"samples? in", baseline["error"])
    assert found, baseline["error"]
    assert float(found[1]) >= 0.3 and int(found[2]) >= 1
    assert f"the baseline trial failed: {baseline['error']}" in out.stderr
    assert lines[-1]["kind"] == "restore" and lines[-1]["verified"] is True
