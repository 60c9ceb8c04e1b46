"""The numpy Generator's state as plain JSON, so a resumed learner draws the same numbers.

PCG64's 128-bit integers do not survive JSON parsers that read numbers as doubles, so they
travel as decimal strings.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from carlatune.errors import UsageError


def make_rng(seed: int | None) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(seed))


def rng_to_json(rng: np.random.Generator) -> dict[str, Any]:
    state = rng.bit_generator.state
    return {"bit_generator": str(state["bit_generator"]),
            "state": str(state["state"]["state"]), "inc": str(state["state"]["inc"]),
            "has_uint32": int(state["has_uint32"]), "uinteger": int(state["uinteger"])}


def rng_from_json(data: Mapping[str, Any]) -> np.random.Generator:
    if data.get("bit_generator") != "PCG64":
        raise UsageError(f"learner state: unsupported random generator "
                         f"{data.get('bit_generator')!r} (expected 'PCG64')")
    bit = np.random.PCG64()
    bit.state = {"bit_generator": "PCG64",
                 "state": {"state": int(data["state"]), "inc": int(data["inc"])},
                 "has_uint32": int(data["has_uint32"]), "uinteger": int(data["uinteger"])}
    return np.random.Generator(bit)
