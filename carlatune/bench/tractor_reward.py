"""How eq 6.15 rewards a slip factor on the tractor: turns with random slips, grouped.

``python -m carlatune.bench.tractor_reward [--turns 600] [--seed 0] [--plant-options JSON]``

The ``tractor`` profile's plant (its options, then ``--plant-options``) drives ``--turns``
turns through ``SimDriver`` and the trial runner, each with a slip factor drawn uniformly
from [``--low``, ``--high``] as a learner explores (eq 6.13 feed-forward, eq 6.14 gains).
Printed: the mean reward of eq 6.15 (``|y_k0| - mean |y|``, mm) of the turns whose slip lies
within ``--width`` of each group centre, its standard deviation in the group at the true
slip, and over all turns the standard deviation of ``|y_k0|`` (mm) and its correlation with
the previous turn's slip. A reward that peaks at the true slip, with a spread there smaller
than the differences between groups, is one a learner can climb (docs/machines/tractor.md,
"Why eq 6.15 was flat").
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import click
import numpy as np

from carlatune.clitypes import FINITE, POSITIVE, SEED
from carlatune.errors import UsageError
from carlatune.profile import Profile

CENTRES = (0.5, 0.55, 0.6, 0.65, 0.7, 0.75)


def tractor_profile(plant_options: dict[str, Any] | None = None) -> Profile:
    """The ``tractor`` profile with ``plant_options`` merged into its plant's; an unknown
    option is refused here, before any turn."""
    from carlatune.bench.machines import with_plant_options
    from carlatune.profile import load_profile

    profile = load_profile("tractor")
    if not plant_options:
        return profile
    return dataclasses.replace(
        profile, driver_config=with_plant_options(profile.driver_config, plant_options))


def measure(turns: int, seed: int, low: float, high: float, width: float,
            plant_options: dict[str, Any] | None = None,
            profile: Profile | None = None) -> dict[str, Any]:
    """The table's numbers; ``profile``: :func:`tractor_profile` of ``plant_options`` when
    the caller has it already."""
    from carlatune.drivers.sim.driver import SimDriver
    from carlatune.drivers.sim.tractor import Tractor
    from carlatune.session import DRY_RUN, build_driver
    from carlatune.trial import OK, run_trial, written_values

    if profile is None:
        profile = tractor_profile(plant_options)
    driver = build_driver(profile, DRY_RUN, seed)
    assert isinstance(driver, SimDriver)
    rng = np.random.default_rng(seed)
    slips, rewards, y0 = [], [], []
    held: dict[str, float] | None = None
    with driver:
        plant = driver.plant
        assert isinstance(plant, Tractor)
        for _ in range(turns):
            slip = float(rng.uniform(low, high))
            values = written_values(profile, {"slip": slip})
            result = run_trial(driver, profile, values, held)
            held = values
            if result.status != OK or result.reward is None:
                raise UsageError(f"a turn with slip {slip:.3f} {result.status}: {result.error}")
            slips.append(slip)
            rewards.append(1000.0 * result.reward)
            y0.append(1000.0 * plant.initial_error)
        true_slip = plant.true_slip
    s, r, y = np.array(slips), np.array(rewards), np.array(y0)
    groups = {}
    for c in CENTRES:
        sel = np.abs(s - c) <= width
        groups[f"{c:g}"] = {"turns": int(sel.sum()),
                            "mean reward (mm)": float(r[sel].mean()) if sel.any() else None}
    at_true = np.abs(s - true_slip) <= width
    return {"settings": {"turns": turns, "seed": seed, "low": low, "high": high,
                         "width": width, "plant_options": plant_options or {}},
            "true slip": true_slip, "groups": groups,
            "reward std at the true slip (mm)": float(r[at_true].std()),
            "std of |y_k0| (mm)": float(y.std()),
            "corr(|y_k0|, previous slip)": float(np.corrcoef(y[1:], s[:-1])[0, 1])}


@click.command()
@click.option("--turns", type=click.IntRange(2), default=600, show_default=True)
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--low", type=FINITE, default=0.45, show_default=True)
@click.option("--high", type=FINITE, default=0.85, show_default=True)
@click.option("--width", type=POSITIVE, default=0.025,
              show_default=True, help="Half-width of each slip group.")
@click.option("--plant-options", metavar="JSON", default=None,
              help="Merged into the tractor profile's plant options, a JSON object.")
@click.option("--json", "as_json", is_flag=True)
def main(turns: int, seed: int, low: float, high: float, width: float,
         plant_options: str | None, as_json: bool) -> None:
    from carlatune.bench.machines import json_object

    if not low < high:
        raise click.BadParameter(f"--low {low} must be below --high {high}")
    try:  # bad input is refused before the first turn (exit code 2)
        opts = json_object("--plant-options", plant_options)
        profile = tractor_profile(opts)
    except UsageError as err:
        raise click.UsageError(str(err)) from None
    try:
        res = measure(turns, seed, low, high, width, opts, profile)
    except UsageError as err:  # a turn that failed: the measurement is void
        raise click.ClickException(str(err)) from None
    if as_json:
        click.echo(json.dumps(res, indent=1))
        return
    click.echo(f"tractor, {turns} turns, slips uniform in [{low}, {high}], seed {seed}, "
               f"plant options {json.dumps(opts or {})}; true slip {res['true slip']:g}")
    head = " | ".join(f"{c:>6}" for c in res["groups"])
    click.echo(f"slip group (+-{width:g}):  {head}")
    vals = " | ".join(f"{g['mean reward (mm)']:+6.1f}" if g["mean reward (mm)"] is not None
                      else f"{'-':>6}" for g in res["groups"].values())
    click.echo(f"mean reward (mm):      {vals}")
    click.echo(f"reward std at the true slip: {res['reward std at the true slip (mm)']:.1f} mm; "
               f"std of |y_k0|: {res['std of |y_k0| (mm)']:.1f} mm; corr(|y_k0|, previous "
               f"slip): {res['corr(|y_k0|, previous slip)']:+.2f}")


if __name__ == "__main__":
    main()
