"""Records of identification experiments for the tests: a set-point step of the process
plant's loop (the drive's own PID running, u recorded), or an open-loop output step."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from carlatune.drivers.sim.process import LinearProcess, Process

from carlatune.identify.record import Record

SETPOINT = 50.0


def closed_loop(model: str, parameters: Mapping[str, float], gains: Mapping[str, float], *,
                noise: float = 0.1, step: float = 10.0, rate: float = 5.0,
                duration: float = 60.0, at: float = 2.0, seed: int = 1,
                umax: float = 100.0, dt: float = 0.05) -> Record:
    """A step of the set-point by ``step`` at ``at`` s, ``duration`` s recorded at
    ``rate``, as a trial records it: the set-point written just before the sample at
    ``at``, each sample read before the plant steps on."""
    plant = Process(model=model, **parameters, noise=noise, gains=dict(gains), dt=dt,
                    setpoint=SETPOINT, umax=umax)
    out = plant.reset(seed=seed)
    every = round(1.0 / (rate * dt))
    t, u, pv = [], [], []
    for k in range(round(duration / dt) + 1):
        inputs = {"sp": SETPOINT + step} if k == round(at / dt) else {}
        if k % every == 0:
            t.append(k * dt)
            u.append(out["u"])
            pv.append(out["pv"])
        out = plant.step(inputs)
    return Record(np.array(t), np.array(u), np.array(pv), step=step, jumps=(at,),
                  u_limits=(0.0, umax))


def open_loop(model: str, parameters: Mapping[str, float], *, bump: float = 5.0,
              noise: float = 0.1, rate: float = 5.0, duration: float = 60.0,
              at: float = 2.0, seed: int = 1) -> Record:
    """An output bump by ``bump`` at ``at`` s, the loop open (the output held)."""
    dt = 1.0 / rate
    process = LinearProcess(model, parameters, dt)
    rng = np.random.default_rng(seed)
    t = np.arange(round(duration / dt) + 1) * dt
    u = np.where(t >= at - 1e-9, 40.0 + bump, 40.0)
    y = [0.0] + [process.step(float(v) - 40.0) for v in u[:-1]]
    pv = SETPOINT + np.asarray(y) + noise * rng.standard_normal(len(t))
    return Record(np.asarray(t, dtype=float), np.asarray(u, dtype=float),
                  np.asarray(pv, dtype=float), step=None, jumps=(at,))
