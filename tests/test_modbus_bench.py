"""The io benchmark runs end to end (tiny sizes: the numbers themselves are its output)."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from carlatune.cli import main


@pytest.mark.timeout(60)
def test_bench_io_measures_rates_and_overhead() -> None:
    result = CliRunner().invoke(main, ["bench", "io", "--rates", "50,100", "--duration", "0.2",
                                       "--rounds", "1", "--reads", "20", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert [p["rate_hz"] for p in data["pacing"]] == [50.0, 100.0]
    assert [p["reads"] for p in data["pacing"]] == [10, 20]
    for p in data["pacing"]:
        assert 0 < p["sustained_hz"] <= p["rate_hz"] * 1.1
        assert 0 <= p["jitter_p50_ms"] <= p["jitter_p99_ms"] <= p["jitter_max_ms"]
    overhead = data["overhead"]
    assert overhead["ratio"] == pytest.approx(overhead["driver_us_per_read"]
                                              / overhead["bare_us_per_read"])


def test_bench_io_refuses_bad_rates() -> None:
    result = CliRunner().invoke(main, ["bench", "io", "--rates", "fast"])
    assert result.exit_code == 2
    assert "--rates: expected numbers" in result.output
