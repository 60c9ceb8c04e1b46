"""The DC motor of thesis section 7.1.2 (Busoniu et al. 2010) as gain tuning.

The thesis does not print the model of its eq 7.3; this is the discrete model of Busoniu et
al. (2010) that it cites, sampled at 0.005 s: ``A = [[1, 0.0049], [0, 0.9540]]``,
``B = [0.0021, 0.8505]``. State ``x = [alpha, alpha_dot]``, angle saturated to [0, 2 pi],
speed to [-16 pi, 16 pi], voltage in [-10, 10] V, goal ``[pi, 0]`` from ``[0, 0]``,
Q = diag(5, 0.01), R = 0.01, 160 steps; no penalties (the thesis: "there are no penalties
involved in this process").
"""

from __future__ import annotations

import math

from carlatune.drivers.sim.state_feedback import StateFeedbackPlant


class DCMotor(StateFeedbackPlant):
    name = "dc-motor"
    dt = 0.005
    A = ((1.0, 0.0049), (0.0, 0.9540))
    B = (0.0021, 0.8505)
    Q = (5.0, 0.01)
    R = 0.01
    x0 = (0.0, 0.0)
    goal = (math.pi, 0.0)
    bounds = ((0.0, 2.0 * math.pi), (-16.0 * math.pi, 16.0 * math.pi))
    u_max = 10.0
    horizon = 160
    penalize_bounds = False
    state_names = ("angle", "speed")
    state_units = ("rad", "rad/s")
    input_name = "voltage"
    input_unit = "V"
    gain_limits = (50.0, 5.0)
