"""The wire winding machine of thesis section 6.2.3: two turning points, a flatness sensor.

The thesis describes the machine in words only; this model follows them. The bobbin's wound
surface is a height profile along its axis (``numpy`` bins of ``resolution`` mm). Each pass
of the traverse lays one layer, a wire diameter high, between the two turning points; where
the traverse slows down to turn it lays ``dwell`` mm^2 more just inside the turning point;
wire sent beyond a flange piles up against it (a hill); a turn short of the flange leaves
the strip beyond it bare (a valley). The wire settles sideways a little every layer
(diffusion), and the edges heal: each layer keeps only the fraction ``carry`` of the
unevenness of the layer below (the wire tension presses a hill down and pulls the next
layer's wire into a valley), so an edge defect is the turning errors of the last few layers,
not of the whole bobbin. The sensor rides on the traverse, ``sensor_lead`` mm ahead of the
wire guide, and sees the surface the wire is about to lie on: the ``sensor_zone`` mm up to
that point, so a turn short of the flange sees little wrong ("if the traversing system turns
too fast, problems close to the flange position will not be detected"). It reports ``dp``,
the mean height there minus the mean height at the centre, in mm, with noise: positive is a
hill, negative a valley (Fig 6.17). The thesis's reward for each side's agent is ``-dp``.

Flat flanges stay ``half_width`` mm from the centre. Round flanges bend outwards as the
bobbin fills (``bend`` mm over a bobbin, the right flange ``right_bend_ratio`` as much), so
the best turning points drift; the strip a bending flange uncovers lies on the flange's
slope, level with the wire beside it. A full bobbin is replaced by an empty one.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping

import numpy as np
import scipy.optimize
from carlatune.drivers.base import Channel
from carlatune.drivers.sim.plant import Plant
from carlatune.drivers.sim.trial import DONE, START, StartEdge, channels, make_rng, require

FLANGE_KINDS = ("flat", "round")


@functools.cache
def _settling_offset(half_width: float, wire: float, dwell: float, dwell_width: float,
                     settling: float, carry: float, resolution: float) -> float:
    twin = WireWinder(half_width=half_width, wire=wire, dwell=dwell, dwell_width=dwell_width,
                      settling=settling, carry=carry, resolution=resolution, sensor_noise=0.0,
                      tension_noise=0.0, action_range=(half_width - 5.0, half_width + 5.0))
    base = half_width - dwell / (2.0 * wire)

    def edge_after(offset: float) -> float:
        twin.reset(seed=0)
        turn = base + offset
        run = {"left_turn": turn, "right_turn": turn, "start": 1.0}
        for _ in range(120):
            twin.step({**run, "start": 0.0})
            out = twin.step(run)
            while out["done"] < 1.0:
                out = twin.step(run)
        return out["edge_right"]

    return float(scipy.optimize.brentq(edge_after, -0.5 * dwell / wire, 0.5 * dwell / wire,
                                       xtol=1e-3))


class WireWinder(Plant):
    name = "wire-winder"
    dt = 0.5

    def __init__(self, *, flange: str = "flat", half_width: float = 50.0, wire: float = 0.5,
                 dwell: float = 0.5, dwell_width: float = 2.0, settling: float = 0.2,
                 carry: float = 0.8,
                 sensor_zone: float = 3.0, sensor_lead: float = 0.5,
                 sensor_noise: float = 0.05,
                 tension_noise: float = 0.02, bend: float | None = None,
                 right_bend_ratio: float = 0.7, layers_per_bobbin: int = 600,
                 traverse_speed: float = 5.0, resolution: float = 0.25,
                 action_range: tuple[float, float] = (45.0, 55.0)) -> None:
        super().__init__()
        require(flange in FLANGE_KINDS, self.name,
                f"flange must be one of {', '.join(FLANGE_KINDS)}, got {flange!r}")
        for key, value in (("half_width", half_width), ("wire", wire), ("sensor_zone", sensor_zone),
                           ("traverse_speed", traverse_speed), ("resolution", resolution),
                           ("dwell_width", dwell_width)):
            require(value > 0, self.name, f"{key} must be > 0, got {value!r}")
        for key, value in (("dwell", dwell), ("sensor_noise", sensor_noise),
                           ("sensor_lead", sensor_lead),
                           ("tension_noise", tension_noise),
                           ("right_bend_ratio", right_bend_ratio)):
            require(value >= 0, self.name, f"{key} must be >= 0, got {value!r}")
        require(0 <= settling <= 0.5, self.name, "settling must be in [0, 0.5] (stability)")
        require(0 <= carry <= 1, self.name, f"carry must be in [0, 1], got {carry!r}")
        require(layers_per_bobbin >= 1, self.name, "layers_per_bobbin must be >= 1")
        lo, hi = action_range
        require(0 < lo < half_width < hi, self.name,
                "action_range must bracket the flange distance half_width")
        if bend is None:
            bend = 3.0 if flange == "round" else 0.0
        require(bend >= 0, self.name, "bend must be >= 0")
        require(flange == "round" or bend == 0, self.name, "flat flanges do not bend")
        self.flange_kind, self.half_width, self.wire = flange, half_width, wire
        self.dwell, self.dwell_width, self.settling = dwell, dwell_width, settling
        self.carry = carry
        self.sensor_zone, self.sensor_noise, self.tension_noise = (sensor_zone, sensor_noise,
                                                                   tension_noise)
        self.sensor_lead = sensor_lead
        self._options = (half_width, wire, dwell, dwell_width, settling, carry, resolution)
        self.bend, self.right_bend_ratio = bend, right_bend_ratio
        self.layers_per_bobbin, self.traverse_speed = layers_per_bobbin, traverse_speed
        self.resolution, self.action_range = resolution, (lo, hi)
        extent = max(hi, half_width + bend) + 2.0
        self._n = math.ceil(2 * extent / resolution)
        self._x = (np.arange(self._n) + 0.5) * resolution - extent
        self._center = np.abs(self._x) <= 10.0
        pass_time = 2 * hi / traverse_speed
        self.trial_time = 3.0 * pass_time + 4 * self.dt
        depth = wire * layers_per_bobbin
        self.inputs = channels(
            Channel("left_turn", "mm", lo, hi, "distance from the centre to the left turn"),
            Channel("right_turn", "mm", lo, hi, "distance from the centre to the right turn"),
            START)
        self.outputs = channels(
            Channel("traverse", "mm", -hi, hi, "position of the traverse (left negative)"),
            Channel("dp_left", "mm", -depth, depth, "sensed flatness at the left turn (Fig 6.17)"),
            Channel("dp_right", "mm", -depth, depth, "sensed flatness at the right turn"),
            Channel("edge_left", "mm", -depth, depth,
                    "true flatness of the last sensor_zone mm at the left flange, at its turn"),
            Channel("edge_right", "mm", -depth, depth,
                    "true flatness of the last sensor_zone mm at the right flange, at its turn"),
            Channel("layer", "", 0.0, float(layers_per_bobbin), "layers wound on this bobbin"),
            Channel("left_flange", "mm", half_width, half_width + bend,
                    "distance from the centre to the left flange"),
            Channel("right_flange", "mm", half_width, half_width + bend,
                    "distance from the centre to the right flange"),
            DONE)
        self._edge = StartEdge()
        self.reset(seed=None)

    def defaults(self) -> dict[str, float]:
        guess = self.half_width - 2.0
        return {"left_turn": guess, "right_turn": guess, "start": 0.0}

    # -- geometry ----------------------------------------------------------------------------
    def flanges(self, layer: float) -> tuple[float, float]:
        """Distances from the centre to the left and right flange after ``layer`` layers."""
        fill = min(1.0, layer / self.layers_per_bobbin)
        out = self.bend * fill
        return self.half_width + out, self.half_width + self.right_bend_ratio * out

    def optimal_turns(self, layer: float) -> tuple[float, float]:
        """The turning points that keep the profile flat at ``layer``: one turn's extra wire
        fills the strip between the turn and the flange that the two passes of a double
        stroke leave bare (``dwell / (2 wire)`` mm wide), corrected by the little that
        settling and healing carry out of the edge zone (:meth:`settling_offset`)."""
        gap = self.dwell / (2.0 * self.wire) - self.settling_offset()
        left, right = self.flanges(layer)
        return left - gap, right - gap

    def settling_offset(self) -> float:
        """How much farther out than the volume balance a flat winding turns, in mm: found
        once per geometry by winding a noise-free flat bobbin (a root search on the offset)."""
        return _settling_offset(*self._options)

    # -- the plant interface -----------------------------------------------------------------
    def reset(self, *, seed: int | None = None) -> dict[str, float]:
        self._rng = make_rng(seed)
        self._edge.reset()
        self._new_bobbin()
        d = self.defaults()
        self._turns = (d["left_turn"], d["right_turn"])
        self._pos = 0.0
        self._dir = 1.0
        self._pass_from = -self._turns[0]
        self._dp = [0.0, 0.0]
        self._pending: tuple[float, float] | None = None
        self._need: set[int] = set()
        self._started = False
        return self._outputs()

    def _new_bobbin(self) -> None:
        self._h = np.zeros(self._n)
        self._layer = 0.0
        self._flange = self.flanges(0.0)
        self._edges = (0.0, 0.0)

    def _measure_edge(self, side: int) -> None:
        """The true flatness of the last ``sensor_zone`` mm at one flange."""
        depth = self.wire * self.layers_per_bobbin
        flange = self._flange[side]
        edges = list(self._edges)
        edges[side] = min(depth, max(-depth, self._flatness(side, flange - self.sensor_zone,
                                                             flange)))
        self._edges = (edges[0], edges[1])

    def step(self, inputs: Mapping[str, float]) -> dict[str, float]:
        if self._edge(inputs.get("start", 0.0)):
            self._pending = (inputs.get("left_turn", self._turns[0]),
                             inputs.get("right_turn", self._turns[1]))
            self._turns = self._pending
            self._need = {0, 1}
            self._started = True
        distance = self.traverse_speed * self.dt
        while distance > 0.0:
            target = self._turns[1] if self._dir > 0 else -self._turns[0]
            room = (target - self._pos) * self._dir
            if room > distance:
                self._pos += self._dir * distance
                break
            distance -= max(0.0, room)
            self._pos = target
            self._turn_here()
        return self._outputs()

    def _turn_here(self) -> None:
        side = 1 if self._dir > 0 else 0
        # the sensor and the profilometer see the surface the wire is about to lie on
        self._measure_edge(side)
        self._dp[side] = self._sense(side)
        self._lay_pass(self._pass_from, self._pos, side)
        self._need.discard(side)
        self._pass_from = self._pos
        self._dir = -self._dir

    def _lay_pass(self, start: float, end: float, side: int) -> None:
        left_f, right_f = self._flange
        lo, hi = min(start, end), max(start, end)
        thick = self.wire * (1.0 + self.tension_noise * self._rng.gauss(0.0, 1.0))
        x = self._x
        inside = (x >= -left_f) & (x <= right_f)
        # the share of each bin the pass covers, so that turning points are not quantized
        half = 0.5 * self.resolution
        cover = (np.clip((hi - x + half) / self.resolution, 0.0, 1.0)
                 * np.clip((x - lo + half) / self.resolution, 0.0, 1.0))
        self._h += np.where(inside, thick * cover, 0.0)
        # the slow-down at the turn lays extra wire just inside the turning point
        sign = 1.0 if side == 1 else -1.0
        inward = (end - x) * sign
        shape = np.where(inside & (inward >= 0) & (inward <= self.dwell_width),
                         1.0 - inward / self.dwell_width, 0.0)
        total = shape.sum()
        if total > 0.0:
            self._h += shape * (self.dwell / (total * self.resolution))
        # wire sent beyond the flange is pushed back against it
        flange = right_f if side == 1 else left_f
        beyond = max(0.0, abs(end) - flange)
        if beyond > 0.0:
            volume = thick * beyond + self.dwell * min(1.0, beyond / self.dwell_width)
            edge = inside & ((flange - np.abs(x)) <= 1.0) & (x * sign > 0)
            self._h[edge] += volume / max(1, int(edge.sum())) / self.resolution
        self._settle(inside)
        self._heal(inside)
        # one pass lays one layer of wire side by side
        self._layer += 1.0
        if self._layer >= self.layers_per_bobbin:
            self._new_bobbin()
        else:
            self._move_flanges(inside)

    def _move_flanges(self, inside: np.ndarray) -> None:
        """A bending flange leans outwards with the radius: the strip it uncovers lies on the
        flange's own slope, level with the wire beside it, not down at the core."""
        self._flange = self.flanges(self._layer)
        left_f, right_f = self._flange
        now = (self._x >= -left_f) & (self._x <= right_f)
        new = np.flatnonzero(now & ~inside)
        # from the wire outwards, so that a strip of several bins takes the wire's level
        # (the left flange's new bins lie below the old ones in index, the right's above)
        for i in [*new[self._x[new] < 0][::-1], *new[self._x[new] >= 0]]:
            inner = i + 1 if self._x[i] < 0 else i - 1
            self._h[i] = self._h[inner]

    def _settle(self, inside: np.ndarray) -> None:
        h = np.where(inside, self._h, 0.0)
        # reflecting walls at the flanges: a bin outside takes its inner neighbour's height
        left = np.roll(h, 1)
        right = np.roll(h, -1)
        left = np.where(np.roll(inside, 1), left, h)
        right = np.where(np.roll(inside, -1), right, h)
        self._h = np.where(inside, h + self.settling * (left + right - 2.0 * h), 0.0)

    def _heal(self, inside: np.ndarray) -> None:
        # about the mean level, so that no wire is lost: what a hill loses the layer takes up
        level = float(self._h[inside].mean())
        self._h = np.where(inside, level + self.carry * (self._h - level), 0.0)

    def _zone_mean(self, lo: float, hi: float) -> float:
        zone = (self._x >= lo) & (self._x <= hi)
        return float(self._h[zone].mean()) if zone.any() else 0.0

    def _flatness(self, side: int, inner: float, outer: float) -> float:
        """Mean height between ``inner`` and ``outer`` mm from the centre minus the centre's."""
        center = float(self._h[self._center].mean())
        if side == 1:
            return self._zone_mean(inner, outer) - center
        return self._zone_mean(-outer, -inner) - center

    def _sense(self, side: int) -> float:
        flange = self._flange[side]
        # the sensor looks sensor_lead mm ahead of the wire guide, never past the flange
        reach = min(self._turns[side] + self.sensor_lead, flange)
        dp = self._flatness(side, reach - self.sensor_zone, reach)
        return dp + self.sensor_noise * self._rng.gauss(0.0, 1.0)

    def _outputs(self) -> dict[str, float]:
        depth = self.wire * self.layers_per_bobbin
        left_f, right_f = self._flange
        return {
            "traverse": self._pos,
            "dp_left": min(depth, max(-depth, self._dp[0])),
            "dp_right": min(depth, max(-depth, self._dp[1])),
            "edge_left": self._edges[0],
            "edge_right": self._edges[1],
            "layer": self._layer,
            "left_flange": left_f,
            "right_flange": right_f,
            "done": 1.0 if self._started and not self._need else 0.0,
        }
