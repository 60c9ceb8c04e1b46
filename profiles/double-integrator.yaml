# The double integrator of the dissertation (section 7.1.1), as a gain-tuning problem: the
# learner tunes the state-feedback gains of u = -K (x - x_g) once per episode; the reward is
# the negated episode cost of eq 7.2 (Q = diag(0, 1), R = 1, -50 on leaving the bounds).
# The best linear policy is the LQR, the reference `carlatune bench machines` scores against.
name: double-integrator
description: Double integrator (thesis 7.1.1) - tune state-feedback gains per episode
machine: double-integrator
driver:
  sim:
    plant: double-integrator
parameters:
  # a safe envelope around the LQR gains (1.41, 0.97); the plant takes up to 5
  k1: {low: 0.0, high: 3.0, baseline: 1.0, unit: "", doc: feedback gain on the velocity}
  k2: {low: 0.0, high: 3.0, baseline: 0.5, unit: "", doc: feedback gain on the position}
signals:
  velocity: {unit: m/s}
  position: {unit: m}
  acceleration: {}
  cost: {}
  done: {}
trial:
  duration: 10.5         # one episode: 200 steps of 0.05 s from [v, p] = [0, 1]
  sample_rate: 20
  end_when:
    - {signal: done, above: 0.5}
reward:
  terms:
    - {metric: final, signal: cost, weight: -1.0}
learner:
  type: carla-budget    # the default learner, its defaults (docs/algorithms.md)
stop:
  trials: 300            # episodes: the budget `carlatune bench machines` scores it at
seed: 0
