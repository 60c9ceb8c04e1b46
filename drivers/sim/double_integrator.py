"""The double integrator of thesis section 7.1.1 (Santamaria et al. 1998) as gain tuning.

State ``x = [v, p]`` (velocity first, as the thesis writes it), unit mass, acceleration
``a`` in [-1, 1], Euler steps of 0.05 s (eq 7.1), Q = diag(0, 1), R = 1, start
``[0, 1]``, goal ``[0, 0]``, 200 steps, -50 and the end of the episode when ``|p| > 1`` or
``|v| > 1``. The thesis's LQR gains are ``K = [sqrt(2), 1]`` (k1 on velocity, k2 on position).
"""

from __future__ import annotations

from carlatune.drivers.sim.state_feedback import StateFeedbackPlant

DT = 0.05


class DoubleIntegrator(StateFeedbackPlant):
    name = "double-integrator"
    dt = DT
    A = ((1.0, 0.0), (DT, 1.0))
    B = (DT, 0.0)
    # eq 7.1 is an Euler step of dv/dt = a, dp/dt = v (not a zero-order hold of it)
    continuous = (((0.0, 0.0), (1.0, 0.0)), (1.0, 0.0))
    Q = (0.0, 1.0)
    R = 1.0
    x0 = (0.0, 1.0)
    goal = (0.0, 0.0)
    bounds = ((-1.0, 1.0), (-1.0, 1.0))
    u_max = 1.0
    horizon = 200
    penalize_bounds = True
    state_names = ("velocity", "position")
    state_units = ("m/s", "m")
    input_name = "acceleration"
    input_unit = "m/s^2"
    gain_limits = (5.0, 5.0)
