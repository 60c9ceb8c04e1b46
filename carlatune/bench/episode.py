"""One trial on a bare plant, without the driver or the tuner: the benchmarks' fast loop."""

from __future__ import annotations

from collections.abc import Mapping

from carlatune.drivers.sim.plant import Plant


def run_episode(plant: Plant, inputs: Mapping[str, float]) -> tuple[dict[str, float], int]:
    """One trial on a bare plant, the protocol the trial runner drives it by: ``start``
    raised with ``inputs`` (a rising edge), steps until ``done``, ``start`` released. The
    outputs at ``done`` and the plant steps taken, the release included."""
    running = {**inputs, "start": 1.0}
    out = plant.step(running)
    steps = 1
    while out["done"] < 1.0:
        out = plant.step(running)
        steps += 1
    plant.step({**running, "start": 0.0})
    return out, steps + 1
