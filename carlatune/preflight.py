"""What a profile asks of a machine, checked against the driver's channels before anything
is opened or written.

The loader checks a profile on its own; only the driver knows the machine's channels and
their limits (a register map, a DBC file, a simulated plant). A value the driver would
refuse mid-run (``Driver.write`` refuses anything outside a channel's limits) is refused
here instead, as one line naming the profile's file, line and key, before the first write.

Each check is a small function over ``(profile, driver)`` that raises
:class:`~carlatune.errors.ProfileError` at the first problem; :data:`CHECKS` runs them in
order, so that a check may rely on the ones before it (every named channel exists before
any limit is looked at).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator, Mapping

import numpy as np

from carlatune.derived import Derivation, derivation
from carlatune.drivers.base import Channel, Driver
from carlatune.errors import CarlatuneError, UsageError
from carlatune.names import suggest
from carlatune.profile.model import Derived, Profile
from carlatune.restore import profile_values
from carlatune.yamlload import Path_

Check = Callable[[Profile, Driver], None]

#: above this many parameters the derived outputs are checked at a sample of the corners
#: of the parameter box (2^n corners are too many), the same sample on every run
MAX_CORNER_PARAMETERS = 12
SAMPLED_CORNERS = 4096
CORNER_SEED = 0


def preflight(profile: Profile, driver: Driver) -> None:
    """Run every check of :data:`CHECKS`; the first problem raises a ProfileError."""
    for check in CHECKS:
        check(profile, driver)


# -- where values and limits come from ----------------------------------------------------

def limits_source(profile: Profile, driver: Driver) -> str:
    """Where the driver's channel limits come from, as the user would look them up: the
    profile's driver key that names the register map, DBC file or plant."""
    if driver.kind == "sim" and profile.driver_kind != "sim":
        return f"the simulated machine {profile.machine!r}"
    config = profile.driver_config
    for key in ("dbc", "map", "plant"):
        if key in config:
            value = config[key]
            where = f"driver.{profile.driver_kind}.{key}"
            return f"{where} {value}" if isinstance(value, str) else where
    return f"driver.{profile.driver_kind}"


def _limits(channel: Channel) -> str:
    return f"[{channel.low:g}, {channel.high:g}]"


def _outside(profile: Profile, driver: Driver, name: str, value: float) -> str | None:
    """Why ``value`` may not be written to input ``name`` ("5 is above the limits of
    channel 'kp' [0, 1] (driver.modbus.map tank.modbus.yaml)"), or None when it may."""
    ch = driver.inputs[name]
    if ch.contains(value):
        return None
    side = "above" if value > ch.high else "below"
    return (f"{value:g} is {side} the limits of channel {name!r} {_limits(ch)} "
            f"({limits_source(profile, driver)})")


def _require_inside(profile: Profile, driver: Driver, path: Path_, name: str,
                    value: float, note: str = "") -> None:
    why = _outside(profile, driver, name, value)
    if why is not None:
        raise profile.error(path, why + note)


# -- the checks ---------------------------------------------------------------------------

def inputs_exist(profile: Profile, driver: Driver) -> None:
    """Every channel the profile writes is an input of the machine."""
    for name, path in profile.written_channels().items():
        if name in driver.inputs:
            continue
        if name in driver.outputs:
            raise profile.error(path, f"channel {name!r} of the machine is read-only (an "
                                      f"output, not an input; {limits_source(profile, driver)})")
        raise profile.error(path, f"the machine has no input {name!r}"
                                  f"{suggest(name, driver.inputs)}; inputs: "
                                  f"{', '.join(sorted(driver.inputs))}")


def outputs_exist(profile: Profile, driver: Driver) -> None:
    """Every recorded signal reads an output of the machine."""
    for s in profile.signals.values():
        if s.read not in driver.outputs:
            raise profile.error(("signals", s.name, "read"),
                                f"the machine has no output {s.read!r}"
                                f"{suggest(s.read, driver.outputs)}; outputs: "
                                f"{', '.join(sorted(driver.outputs))}")


def parameters_inside_limits(profile: Profile, driver: Driver) -> None:
    """A written parameter's bounds and baseline lie inside its channel's limits: the
    learner proposes values anywhere between the bounds."""
    for p in profile.parameters.values():
        if p.write is None:
            continue
        where = ("parameters", p.name)
        _require_inside(profile, driver, (*where, "baseline"), p.write, p.baseline)
        note = f"; the parameter ranges over [{p.low:g}, {p.high:g}]"
        _require_inside(profile, driver, (*where, "low"), p.write, p.low, note)
        _require_inside(profile, driver, (*where, "high"), p.write, p.high, note)


def corners(bounds: Mapping[str, tuple[float, float]]) -> Iterator[dict[str, float]]:
    """The corners of the parameter box: all 2^n of them up to
    :data:`MAX_CORNER_PARAMETERS` parameters, above that a fixed sample of
    :data:`SAMPLED_CORNERS`."""
    names = list(bounds)
    if len(names) <= MAX_CORNER_PARAMETERS:
        for picks in itertools.product((0, 1), repeat=len(names)):
            yield {n: bounds[n][k] for n, k in zip(names, picks, strict=True)}
        return
    rng = np.random.default_rng(CORNER_SEED)
    for picks in rng.integers(0, 2, size=(SAMPLED_CORNERS, len(names))):
        yield {n: bounds[n][int(k)] for n, k in zip(names, picks, strict=True)}


def derived_inside_limits(profile: Profile, driver: Driver) -> None:
    """Every derivation computes, at the baseline and at every corner of the parameter box,
    a finite value inside its channel's limits for each output it writes."""
    if not profile.derived:
        return
    points = [("the baseline", profile.baseline),
              *(("the corner", c) for c in corners(profile.bounds))]
    for d in profile.derived.values():
        try:
            fn = derivation(d.using)
        except UsageError as err:
            raise profile.error(("derived", d.name, "using"), str(err)) from None
        for label, point in points:
            where = f"{label} {_show(point)}"
            outputs = _derive(profile, d, fn, point, where)
            for output, channel in d.writes.items():
                why = _outside(profile, driver, channel, outputs[output])
                if why is not None:
                    raise profile.error(("derived", d.name, "writes", output),
                                        f"output {output!r} of derivation {d.using!r} at "
                                        f"{where}: {why}; the parameters range over "
                                        f"{_box(profile)}")


def _derive(profile: Profile, d: Derived, fn: Derivation, point: Mapping[str, float],
            where: str) -> dict[str, float]:
    """The outputs ``d`` writes, computed at ``point``: each one there and finite."""
    try:
        produced = fn(point, d.options)
    except Exception as err:
        # whatever a derivation raises at a point the learner may try is the profile's
        # problem (its choice of derivation, options and bounds), so it is named as such
        what = str(err) if isinstance(err, CarlatuneError) else f"{type(err).__name__}: {err}"
        raise profile.error(("derived", d.name), f"derivation {d.using!r} fails at {where}: "
                                                 f"{what}") from None
    out: dict[str, float] = {}
    for output in d.writes:
        path = ("derived", d.name, "writes", output)
        if not isinstance(produced, Mapping) or output not in produced:
            gives = (", ".join(sorted(map(str, produced))) if isinstance(produced, Mapping)
                     else f"{type(produced).__name__}, not a mapping")
            raise profile.error(path, f"derivation {d.using!r} gives no output {output!r} "
                                      f"at {where} (it gives: {gives})")
        value = produced[output]
        try:
            out[output] = float(value)
        except (TypeError, ValueError):
            out[output] = math.nan
        if not math.isfinite(out[output]):
            raise profile.error(path, f"derivation {d.using!r} gives {value!r} for "
                                      f"{output!r} at {where}: not a finite number")
    return out


def start_edge_inside_limits(profile: Profile, driver: Driver) -> None:
    """The start channel can take the edge a trial writes (1, then 0)."""
    name = profile.trial.start
    if name is None:
        return
    for value in (1.0, 0.0):
        why = _outside(profile, driver, name, value)
        if why is not None:
            raise profile.error(("trial", "start"),
                                f"a trial's start edge writes 1 then 0 to {name!r}: {why}")


def excitation_inside_limits(profile: Profile, driver: Driver) -> None:
    """Every timed write of a trial lies inside its channel's limits."""
    for i, x in enumerate(profile.trial.excitation):
        for name, value in x.write.items():
            _require_inside(profile, driver, ("trial", "excitation", i, "write", name),
                            name, value)


def abort_writes_inside_limits(profile: Profile, driver: Driver) -> None:
    """Every write after an aborted trial lies inside its channel's limits (refused then, it
    would leave the machine as the abort found it)."""
    for name, value in profile.safety.abort_writes.items():
        _require_inside(profile, driver, ("safety", "abort_writes", name), name, value)


def owner_channel(profile: Profile, driver: Driver) -> None:
    """The ownership token's channel (``safety.owner``, :mod:`carlatune.owner`) is an input
    the medium can read back (``inputs_exist`` has seen that it is an input), and its limits
    leave at least two whole numbers to draw a token from, so that one differs from what
    the channel held."""
    from carlatune.owner import TOKEN_HIGH, TOKEN_LOW, token_range

    name = profile.safety.owner
    if name is None:
        return
    path = ("safety", "owner")
    if not driver.reads_back(name):
        raise profile.error(path, f"channel {name!r} cannot be read back from the machine "
                                  f"({limits_source(profile, driver)}), so the run could not "
                                  "check its token there: name a spare channel that can be "
                                  "written and read (a holding register with access rw)")
    low, high = token_range(driver.inputs[name])
    if high - low < 1:
        raise profile.error(path, f"channel {name!r} holds no token: its limits "
                                  f"{_limits(driver.inputs[name])} leave fewer than two whole "
                                  f"numbers between {TOKEN_LOW} and {TOKEN_HIGH} "
                                  f"({limits_source(profile, driver)})")


def restorable(profile: Profile, driver: Driver) -> None:
    """Every written channel can be put back at the end (carlatune/restore.py): read from
    the machine before the first write, or given by the profile where the medium cannot
    read it; ``safety.restore`` names only written channels, inside their limits."""
    known = profile_values(profile)
    written = profile.written_channels()
    for name, path in written.items():
        if name not in known and not driver.reads_back(name):
            raise profile.error(path, f"channel {name!r} cannot be read back from the "
                                      f"machine ({driver.kind}), so its value before the run "
                                      "is unknown and could not be put back: give it as "
                                      f"safety.restore.{name}")
    for name, value in profile.safety.restore.items():
        path = ("safety", "restore", name)
        if name not in written:
            raise profile.error(path, f"the run never writes {name!r}: nothing to put back")
        _require_inside(profile, driver, path, name, value)


def bump_channels(profile: Profile, driver: Driver) -> None:
    """An output bump's channels (``identify.bump``) are inputs of the machine that read
    back (what the experiment reads first is what it puts back and checks), the manual
    value lies inside the mode channel's limits, and the bump is smaller than the output's
    range. Whether the bump fits from the output the drive holds is known only once that
    is read: :mod:`carlatune.experiment` refuses it then, before the first write."""
    bump = profile.identify.bump
    if bump is None:
        return
    for key, name in (("mode", bump.mode), ("output", bump.output)):
        path = ("identify", "bump", key)
        if name not in driver.inputs:
            if name in driver.outputs:
                raise profile.error(path, f"channel {name!r} of the machine is read-only (an "
                                          "output, not an input; "
                                          f"{limits_source(profile, driver)}): the bump "
                                          "writes it")
            raise profile.error(path, f"the machine has no input {name!r}"
                                      f"{suggest(name, driver.inputs)}; inputs: "
                                      f"{', '.join(sorted(driver.inputs))}")
        if not driver.reads_back(name):
            raise profile.error(path, f"channel {name!r} cannot be read back from the "
                                      f"machine ({driver.kind}): the bump puts back and "
                                      "checks what it read there, so it needs a channel "
                                      "that reads back (a holding register)")
    _require_inside(profile, driver, ("identify", "bump", "manual"), bump.mode, bump.manual)
    ch = driver.inputs[bump.output]
    if abs(bump.size) >= ch.high - ch.low:
        raise profile.error(("identify", "bump", "size"),
                            f"a bump of {bump.size:g} does not fit in the limits of channel "
                            f"{bump.output!r} {_limits(ch)} "
                            f"({limits_source(profile, driver)}) from any output")


#: the checks :func:`preflight` runs, in order; each raises at its first problem
CHECKS: list[Check] = [
    inputs_exist,
    outputs_exist,
    parameters_inside_limits,
    derived_inside_limits,
    start_edge_inside_limits,
    excitation_inside_limits,
    abort_writes_inside_limits,
    owner_channel,
    restorable,
    bump_channels,
]


def _show(values: Mapping[str, float]) -> str:
    return ", ".join(f"{n}={v:g}" for n, v in values.items())


def _box(profile: Profile) -> str:
    return ", ".join(f"{p.name} [{p.low:g}, {p.high:g}]" for p in profile.parameters.values())
