"""The two water reservoirs of thesis section 6.2.4: two provinces choose target levels.

The thesis's numbers, kept as given: levels run from empty (0) to full (1); per time unit
the rain in each province is N(0.5, 0.1) and the demand 0.5; each valve to the sea passes at
most 0.35; water moved between the reservoirs costs ``50 (level_2 - level_1 + 1)`` per unit
(eq 6.16; ``level_1`` of the giving, ``level_2`` of the asking reservoir, so downhill is
cheap); the external source costs 0.5 per unit when one province uses it in a time unit and
4 when both do; an episode (one trial) runs 50 time units from random levels.

The thesis states the rules in words; their order within a time unit is this model's:

1. rain falls and the demand is drawn (both at once, so a unit's net inflow is N(0, 0.1));
2. emergencies: a reservoir above full sends the excess to the other one while it has room,
   one below empty asks the other for water while it has some (priced by eq 6.16); only what
   the other cannot take or give goes to or comes from the external source, which is thus
   used only when both are full or both are empty;
3. control: a reservoir above its target gives the surplus to the other one if that one is
   below its own target (priced by eq 6.16), and lets the rest go to the sea through its
   valve, at most 0.35 per unit.

Two options choose how the text is read where it leaves room (defaults: the literal reading):

- ``price_levels``: the levels eq 6.16 prices a transfer on, and that tell which reservoir
  lies higher: ``water`` (the water's levels at the moment of the transfer) or ``targets``
  (the levels the two provinces keep);
- ``uphill``: whether water is ever moved to the reservoir lying higher. With ``false`` the
  connection works by gravity only: a reservoir lying lower shares no surplus with one lying
  higher and cannot help it in an emergency, so that one turns to the external source as if
  the pair were full or empty.

``transfer_scale`` is the factor of eq 6.16 (50 as printed).

``cost`` is the common cost of both provinces (the thesis's reward is its negative);
``cost1`` and ``cost2`` split it by who pays (the asking province pays a transfer, each
province its own use of the external source).
"""

from __future__ import annotations

from collections.abc import Mapping

from carlatune.drivers.base import Channel
from carlatune.drivers.sim.plant import Plant
from carlatune.drivers.sim.trial import DONE, START, StartEdge, channels, make_rng, require

PRICE_LEVELS = ("water", "targets")


def transfer_price(giver_level: float, asker_level: float, scale: float = 50.0) -> float:
    """Cost of one unit of water moved between the reservoirs (thesis eq 6.16)."""
    return scale * (asker_level - giver_level + 1.0)


class Reservoirs(Plant):
    name = "reservoirs"
    dt = 1.0

    def __init__(self, *, rain_mean: float = 0.5, rain_std: float = 0.1, demand: float = 0.5,
                 valve: float = 0.35, external_single: float = 0.5,
                 external_both: float = 4.0, horizon: int = 50, transfer_scale: float = 50.0,
                 price_levels: str = "water", uphill: bool = True) -> None:
        super().__init__()
        require(price_levels in PRICE_LEVELS, self.name,
                f"price_levels must be one of {', '.join(PRICE_LEVELS)}, got {price_levels!r}")
        require(isinstance(uphill, bool), self.name,
                f"uphill must be true or false, got {uphill!r}")
        for key, value in (("rain_std", rain_std), ("valve", valve), ("rain_mean", rain_mean),
                           ("demand", demand), ("external_single", external_single),
                           ("external_both", external_both),
                           ("transfer_scale", transfer_scale)):
            require(value >= 0, self.name, f"{key} must be >= 0, got {value!r}")
        require(horizon >= 1, self.name, "horizon must be >= 1 time unit")
        self.rain_mean, self.rain_std, self.demand = rain_mean, rain_std, demand
        self.valve, self.external_single, self.external_both = (valve, external_single,
                                                                external_both)
        self.horizon = horizon
        self.transfer_scale, self.price_levels, self.uphill = (transfer_scale, price_levels,
                                                               uphill)
        self.trial_time = horizon * self.dt
        self.inputs = channels(
            Channel("target1", "", 0.0, 1.0, "target level of reservoir 1 (0 empty, 1 full)"),
            Channel("target2", "", 0.0, 1.0, "target level of reservoir 2"),
            START)
        self.outputs = channels(
            Channel("level1", "", 0.0, 1.0, "level of reservoir 1"),
            Channel("level2", "", 0.0, 1.0, "level of reservoir 2"),
            Channel("transfer", "", -2.0, 2.0, "water moved from reservoir 1 to 2 this unit"),
            Channel("sea1", "", 0.0, valve, "released to the sea by reservoir 1 this unit"),
            Channel("sea2", "", 0.0, valve, "released to the sea by reservoir 2 this unit"),
            Channel("external1", "", -2.0, 2.0,
                    "from (+) or to (-) the external source, reservoir 1, this unit"),
            Channel("external2", "", -2.0, 2.0,
                    "from (+) or to (-) the external source, reservoir 2, this unit"),
            Channel("cost", "", 0.0, float("inf"), "common cost of this episode so far"),
            Channel("cost1", "", 0.0, float("inf"), "province 1's share of the cost"),
            Channel("cost2", "", 0.0, float("inf"), "province 2's share of the cost"),
            Channel("elapsed", "", 0.0, float(horizon), "time units of this episode"),
            DONE)
        self._edge = StartEdge()
        self.reset(seed=None)

    def reset(self, *, seed: int | None = None) -> dict[str, float]:
        self._rng = make_rng(seed)
        self._edge.reset()
        self._l = [self._rng.random(), self._rng.random()]
        self._targets = (0.5, 0.5)
        self._costs = [0.0, 0.0]
        self._flows = (0.0, 0.0, 0.0, 0.0, 0.0)
        self._t = 0
        self._running = False
        self._started = False
        return self._outputs()

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        if self._edge(inputs.get("start", 0.0)):
            self._targets = (inputs.get("target1", 0.5), inputs.get("target2", 0.5))
            # each episode starts from random levels (thesis)
            self._l = [self._rng.random(), self._rng.random()]
            self._costs = [0.0, 0.0]
            self._t = 0
            self._running = self._started = True
        if self._running:
            self._time_unit()
            self._t += 1
            self._running = self._t < self.horizon
        else:
            self._flows = (0.0, 0.0, 0.0, 0.0, 0.0)
        return self._outputs()

    def _time_unit(self) -> None:
        lv = self._l
        for i in (0, 1):
            lv[i] += self._rng.gauss(self.rain_mean, self.rain_std) - self.demand
        moved = self._emergencies()
        external = self._external()
        moved += self._control()
        sea = [0.0, 0.0]
        for i in (0, 1):
            surplus = lv[i] - self._targets[i]
            if surplus > 0.0:
                sea[i] = min(self.valve, surplus)
                lv[i] -= sea[i]
        self._flows = (moved, sea[0], sea[1], external[0], external[1])

    def _levels(self) -> tuple[float, float]:
        """The levels eq 6.16 prices on (``price_levels``)."""
        if self.price_levels == "targets":
            return self._targets
        lv = self._l
        return min(1.0, max(0.0, lv[0])), min(1.0, max(0.0, lv[1]))

    def _can_flow(self, giver: int) -> bool:
        """Whether water may go from ``giver`` to the other reservoir (``uphill``)."""
        if self.uphill:
            return True
        level = self._levels()
        return level[giver] >= level[1 - giver]

    def _move(self, giver: int, amount: float, asker: int) -> float:
        """Move water between the reservoirs; the asking province pays eq 6.16. Returns the
        signed flow from reservoir 1 to 2."""
        lv = self._l
        level = self._levels()
        price = transfer_price(level[giver], level[1 - giver], self.transfer_scale)
        self._costs[asker] += price * amount
        lv[giver] -= amount
        lv[1 - giver] += amount
        return amount if giver == 0 else -amount

    def _emergencies(self) -> float:
        lv = self._l
        moved = 0.0
        for i in (0, 1):
            j = 1 - i
            if lv[i] > 1.0 and lv[j] < 1.0 and self._can_flow(i):
                moved += self._move(i, min(lv[i] - 1.0, 1.0 - lv[j]), asker=i)
            elif lv[i] < 0.0 and lv[j] > 0.0 and self._can_flow(j):
                moved += self._move(j, min(-lv[i], lv[j]), asker=i)
        return moved

    def _external(self) -> tuple[float, float]:
        lv = self._l
        used = [0.0, 0.0]
        for i in (0, 1):
            if lv[i] > 1.0:
                used[i] = 1.0 - lv[i]
            elif lv[i] < 0.0:
                used[i] = -lv[i]
            lv[i] -= -used[i]
        price = self.external_both if used[0] and used[1] else self.external_single
        for i in (0, 1):
            self._costs[i] += price * abs(used[i])
        return used[0], used[1]

    def _control(self) -> float:
        lv = self._l
        moved = 0.0
        for i in (0, 1):
            j = 1 - i
            surplus = lv[i] - self._targets[i]
            need = self._targets[j] - lv[j]
            if surplus > 0.0 and need > 0.0 and self._can_flow(i):
                moved += self._move(i, min(surplus, need), asker=j)
        return moved

    def _outputs(self) -> dict[str, float]:
        moved, sea1, sea2, ext1, ext2 = self._flows
        return {
            "level1": min(1.0, max(0.0, self._l[0])),
            "level2": min(1.0, max(0.0, self._l[1])),
            "transfer": moved,
            "sea1": sea1,
            "sea2": sea2,
            "external1": ext1,
            "external2": ext2,
            "cost": self._costs[0] + self._costs[1],
            "cost1": self._costs[0],
            "cost2": self._costs[1],
            "elapsed": float(self._t),
            "done": 1.0 if self._started and not self._running else 0.0,
        }
