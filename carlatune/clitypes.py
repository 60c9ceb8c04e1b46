"""Click parameter types the commands share: numbers that must be finite.

``click.FloatRange(0, min_open=True)`` accepts ``inf`` and click's ``float`` accepts ``nan``;
a time scale or a duration of either hangs or overflows much later, far from the option
that caused it. These refuse them where the option is parsed (exit 2, naming the option).
"""

from __future__ import annotations

import math
from typing import Any

import click


class FiniteFloat(click.FloatRange):
    """A ``FloatRange`` that also refuses ``inf`` and ``nan``."""

    name = "finite float"

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Any:
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return number


#: a duration, a rate or a scale: finite and above zero
POSITIVE = FiniteFloat(0.0, min_open=True)
#: any finite number
FINITE = FiniteFloat()
#: a seed of numpy's generators, which refuse negative ones
SEED = click.IntRange(0, 2**32 - 1)
