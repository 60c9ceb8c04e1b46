"""What ``carlatune serve NAME`` serves, and what a field-bus profile's dry run simulates.

NAME is a simulated profile (a file, a sibling of the field-bus profile asking, or a built-in
name) or a registered plant. A profile gives its plant *and* its ``driver.sim.options``; a bare
plant runs with its defaults. Where a profile and a plant share a name (``linear-motor``) the
profile wins: a field-bus twin names its source profile in ``machine``, and the served machine
must be the one its dry run simulates. The register map and DBC stay the plant's
(``profiles/maps/<plant>.*``, or the hand-written files of
:data:`carlatune.drivers.serve.maps.HAND_WRITTEN`): options change the physics, not the
channels (a process plant whose options rename its channels needs a map of those names).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from carlatune.drivers.sim.plant import PLANTS, Plant, make_plant
from carlatune.errors import UsageError
from carlatune.names import suggest


@dataclass(frozen=True)
class Machine:
    """A plant with the options it is built with, and where they came from."""

    plant: str
    options: Mapping[str, Any] = field(default_factory=dict)
    #: the simulated profile it came from; None for a bare plant name
    profile: Path | None = None

    def build(self) -> Plant:
        return make_plant(self.plant, **dict(self.options))

    def label(self, name: str) -> str:
        """``wire-winder-round (plant wire-winder, flange=round)``; just ``name`` when it
        says everything (a bare plant, or a profile named as its option-free plant)."""
        shown = [f"{k}={v}" for k, v in self.options.items()]
        if name == self.plant and not shown:
            return name
        return f"{name} ({', '.join([f'plant {self.plant}', *shown])})"

    def sim_config(self) -> dict[str, Any]:
        """The ``driver: {sim: ...}`` section that simulates this machine."""
        config: dict[str, Any] = {"plant": self.plant}
        if self.options:
            config["options"] = dict(self.options)
        return config


def _looks_like_a_path(name: str) -> bool:
    return name.endswith((".yaml", ".yml")) or "/" in name


def _from_profile(path: Path) -> Machine:
    from carlatune.profile import load_profile

    profile = load_profile(path)
    if profile.driver_kind != "sim":
        raise UsageError(f"{path}: profile {profile.name!r} drives a {profile.driver_kind} "
                         "machine, not a simulated plant: nothing to serve")
    config = profile.driver_config
    plant, options = config.get("plant"), config.get("options") or {}
    if not isinstance(plant, str) or not isinstance(options, Mapping):
        raise UsageError(f"{path}: driver.sim needs a plant name and a mapping of options")
    return Machine(plant, dict(options), path)


def resolve_machine(name: str, *, near: Path | None = None) -> Machine:
    """The machine NAME stands for: a profile file; ``<near>/<NAME>.yaml`` (a field-bus
    profile's own folder); a built-in simulated profile; else a registered plant."""
    from carlatune.profile.load import builtin_dir, builtin_names

    if _looks_like_a_path(name):
        path = Path(name)
        if not path.is_file():
            raise UsageError(f"{path}: no such profile file")
        return _from_profile(path)
    candidates = [near / f"{name}.yaml"] if near is not None else []
    candidates.append(builtin_dir() / f"{name}.yaml")
    for path in candidates:
        if path.is_file() and _is_sim(path):
            return _from_profile(path)
    if name in PLANTS:
        return Machine(name)
    sims = [n for n in builtin_names() if _is_sim(builtin_dir() / f"{n}.yaml")]
    known = sorted({*sims, *PLANTS})
    raise UsageError(f"unknown machine {name!r}{suggest(name, known)}: give a simulated "
                     f"profile ({', '.join(sims)}), a profile file, or a plant "
                     f"({', '.join(sorted(PLANTS))})")


def profile_machines(plant: str) -> list[Machine]:
    """The machines the built-in simulated profiles make of ``plant`` (its option sets)."""
    from carlatune.profile.load import builtin_dir, builtin_names

    paths = (builtin_dir() / f"{n}.yaml" for n in builtin_names())
    machines = (_from_profile(p) for p in paths if _is_sim(p))
    return [m for m in machines if m.plant == plant]


def _is_sim(path: Path) -> bool:
    """Whether a profile file drives a simulated plant, read cheaply (no validation): a
    field-bus profile of the same name is no machine to serve."""
    from carlatune.errors import ProfileError
    from carlatune.yamlload import read_yaml

    try:
        data = read_yaml(path, "profile").data
    except ProfileError:
        return True  # let the loader name what is wrong with it
    driver = data.get("driver") if isinstance(data, dict) else None
    return isinstance(driver, dict) and "sim" in driver
