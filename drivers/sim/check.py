"""A contract checker for simulated plants, as gymnasium's ``check_env``.

``check_plant(plant)`` raises :class:`PlantContractError` naming the plant and the channel
at the first breach of the plant contract (``drivers/sim/plant.py``, docs/architecture.md):
channels well formed, ``reset`` returning every output, the same seed giving the same
rollout, outputs finite and inside their limits under random inputs inside the input limits,
an output named as an input reading back what that input holds, and ``start``/``done``
behaving as the trial protocol needs.

A plant with neither ``start`` nor ``done`` runs continuously, as a drive running its own
loop does (the process plant): a profile drives it with ``trial.start: null``, so it needs
no finite ``trial_time`` and no trial protocol; everything else is checked alike.
"""

from __future__ import annotations

import math
import random
from collections.abc import Mapping

from carlatune.drivers.base import Channel
from carlatune.drivers.sim.plant import Plant


class PlantContractError(AssertionError):
    """A plant breaks the plant contract; the message names the plant and what failed."""


def _fail(plant: Plant, message: str) -> PlantContractError:
    return PlantContractError(f"plant {plant.name or type(plant).__name__!r}: {message}")


def _check_channels(plant: Plant, kind: str, chans: Mapping[str, Channel]) -> None:
    if not chans:
        raise _fail(plant, f"has no {kind}")
    for key, ch in chans.items():
        if not isinstance(ch, Channel) or ch.name != key:
            raise _fail(plant, f"{kind} entry {key!r} is not a Channel named {key!r}")
        if not ch.low <= ch.high or math.isnan(ch.low) or math.isnan(ch.high):
            raise _fail(plant, f"{kind} {key!r}: limits [{ch.low}, {ch.high}] are not ordered")


def _check_outputs(plant: Plant, out: Mapping[str, float], when: str) -> None:
    if set(out) != set(plant.outputs):
        missing = sorted(set(plant.outputs) - set(out))
        extra = sorted(set(out) - set(plant.outputs))
        raise _fail(plant, f"{when}: outputs missing {missing}, unexpected {extra}")
    for name, value in out.items():
        ch = plant.outputs[name]
        if not isinstance(value, float | int) or not math.isfinite(value):
            raise _fail(plant, f"{when}: output {name!r} is not a finite number: {value!r}")
        if not ch.contains(value):
            raise _fail(plant, f"{when}: output {name!r} = {value!r} is outside "
                               f"[{ch.low:g}, {ch.high:g}] {ch.unit}".rstrip())


def _check_read_back(plant: Plant, out: Mapping[str, float], held: Mapping[str, float],
                     when: str) -> None:
    """An output named as an input reads back the value that input holds."""
    for name in sorted(set(out) & set(plant.inputs)):
        if out[name] != held[name]:
            raise _fail(plant, f"{when}: output {name!r} = {out[name]!r} does not read back "
                               f"input {name!r} = {held[name]!r}")


def _random_inputs(plant: Plant, rng: random.Random, start: float) -> dict[str, float]:
    values: dict[str, float] = {}
    for name, ch in plant.inputs.items():
        if name == "start":
            values[name] = start
            continue
        lo = ch.low if math.isfinite(ch.low) else -1e3
        hi = ch.high if math.isfinite(ch.high) else 1e3
        values[name] = rng.uniform(lo, hi)
    return values


def _rollout(plant: Plant, seed: int, steps: int) -> list[dict[str, float]]:
    """Random inputs inside their limits, a new candidate at every rising edge of start."""
    rng = random.Random(seed + 7919)
    trace = [plant.reset(seed=seed)]
    _check_outputs(plant, trace[0], f"reset(seed={seed})")
    _check_read_back(plant, trace[0], plant.defaults(), f"reset(seed={seed})")
    start = 0.0
    continuous = "start" not in plant.inputs
    inputs = _random_inputs(plant, rng, start)
    for k in range(steps):
        if rng.random() < 0.05:
            start = 1.0 - start
            if continuous:
                inputs = _random_inputs(plant, rng, start)
            else:
                if start:
                    inputs = _random_inputs(plant, rng, start)
                inputs["start"] = start
        out = plant.step(inputs)
        _check_outputs(plant, out, f"step {k} of a random rollout")
        _check_read_back(plant, out, inputs, f"step {k} of a random rollout")
        trace.append(dict(out))
    return trace


def _run_until_done(plant: Plant, inputs: dict[str, float], limit: int, what: str) -> int:
    for k in range(limit):
        if plant.step(inputs)["done"] >= 1.0:
            return k + 1
    raise _fail(plant, f"{what}: done never reached 1 within trial_time "
                       f"({plant.trial_time:g} s, {limit} steps)")


def check_plant(plant: Plant, *, seed: int = 0, steps: int = 400) -> None:
    """Check ``plant`` against the plant contract; raise :class:`PlantContractError` if not."""
    if not plant.name:
        raise _fail(plant, "has no registry name")
    if not (isinstance(plant.dt, float | int) and math.isfinite(plant.dt) and plant.dt > 0):
        raise _fail(plant, f"dt must be a positive number, got {plant.dt!r}")
    _check_channels(plant, "inputs", plant.inputs)
    _check_channels(plant, "outputs", plant.outputs)
    continuous = "start" not in plant.inputs and "done" not in plant.outputs
    if not continuous:
        start = plant.inputs.get("start")
        if start is None or not (start.low <= 0.0 and start.high >= 1.0):
            raise _fail(plant, "needs a 'start' input that takes 0 and 1")
        if "done" not in plant.outputs:
            raise _fail(plant, "needs a 'done' output")
        if not (math.isfinite(plant.trial_time) and plant.trial_time > 0):
            raise _fail(plant, f"trial_time must be finite and positive, got "
                               f"{plant.trial_time!r}")
    defaults = plant.defaults()
    if set(defaults) != set(plant.inputs):
        raise _fail(plant, f"defaults() gives {sorted(defaults)}, "
                           f"inputs are {sorted(plant.inputs)}")
    for name, value in defaults.items():
        if not plant.inputs[name].contains(value):
            raise _fail(plant, f"default of input {name!r} = {value!r} is outside its limits")

    # seeding and determinism: the same seed, the same rollout
    first = _rollout(plant, seed, steps)
    again = _rollout(plant, seed, steps)
    for k, (a, b) in enumerate(zip(first, again, strict=True)):
        if a != b:
            diff = sorted(n for n in a if a[n] != b[n])
            raise _fail(plant, f"not deterministic for seed {seed}: step {k} differs in {diff}")
    if continuous:
        return

    # start and done: idle before a trial, a rising edge begins one, done within trial_time,
    # held high start begins nothing more, the next edge begins the next trial
    limit = math.ceil(plant.trial_time / plant.dt) + 5
    out = plant.reset(seed=seed)
    if out["done"] != 0.0:
        raise _fail(plant, "done must be 0 before the first trial")
    idle = dict(defaults, start=0.0)
    for _ in range(3):
        if plant.step(idle)["done"] != 0.0:
            raise _fail(plant, "done became 1 with no trial started")
    running = dict(defaults, start=1.0)
    if plant.step(running)["done"] != 0.0:
        raise _fail(plant, "done is 1 on the step a trial begins")
    _run_until_done(plant, running, limit, "first trial")
    for _ in range(3):
        if plant.step(running)["done"] != 1.0:
            raise _fail(plant, "holding start high began another trial (edge, not level)")
    plant.step(idle)
    if plant.step(running)["done"] != 0.0:
        raise _fail(plant, "a second rising edge of start did not begin a trial")
    _run_until_done(plant, running, limit, "second trial")
