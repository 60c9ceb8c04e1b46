"""The io benchmark runs end to end (tiny sizes: the numbers themselves are its output)."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from carlatune.bench.io import paced
from carlatune.cli import main


@pytest.mark.timeout(60)
def test_bench_io_measures_rates_and_overhead() -> None:
    result = CliRunner().invoke(main, ["bench", "io", "--rates", "50,100", "--duration", "0.2",
                                       "--rounds", "1", "--reads", "20", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert [p["rate_hz"] for p in data["pacing"]] == [50.0, 100.0]
    assert [p["reads"] for p in data["pacing"]] == [10, 20]
    for p in data["pacing"]:  # measured; the values are the machine's (see the next test)
        assert p["sustained_hz"] > 0 and 0 <= p["missed"] <= p["reads"]
        assert 0 <= p["jitter_p50_ms"] <= p["jitter_p99_ms"] <= p["jitter_max_ms"]
    overhead = data["overhead"]
    assert overhead["driver_us_per_read"] > 0 and overhead["bare_us_per_read"] > 0


def test_pacing_on_a_counted_clock() -> None:
    """The pacing loop's arithmetic, on a clock of its own: reads of 1 ms on a 20 ms grid,
    one of them stalled for 50 ms, which makes the next start 30 ms late (a missed slot)
    and the one after 11 ms late, then the grid is met again."""
    clock = [0.0]
    reads: list[float] = []

    def read() -> None:
        reads.append(clock[0])
        clock[0] += 0.05 if len(reads) == 4 else 0.001

    def sleep(seconds: float) -> None:
        clock[0] += seconds

    p = paced(read, lambda: clock[0], sleep, rate=50.0, duration=0.2)
    assert p["reads"] == len(reads) == 10 and p["missed"] == 1
    assert p["jitter_max_ms"] == pytest.approx(30.0)
    assert p["jitter_p50_ms"] == pytest.approx(0.0, abs=1e-9)
    assert p["sustained_hz"] == pytest.approx(50.0)  # first and last start on the grid
    assert reads[5] - reads[4] == pytest.approx(0.001)  # late reads are not spaced out


def test_bench_io_refuses_bad_rates() -> None:
    result = CliRunner().invoke(main, ["bench", "io", "--rates", "fast"])
    assert result.exit_code == 2
    assert "--rates: expected numbers" in result.output
