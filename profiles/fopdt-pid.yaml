# A generic industrial loop: a first-order-plus-dead-time process under a PID (parallel form,
# output limits with anti-windup, filtered derivative on the measurement). Copy this file to
# tune a loop of your own: point `driver` at your controller (modbus: or can:, see
# docs/drivers.md), name the gains it holds under `parameters`, and keep the step test.
name: fopdt-pid
description: Generic loop (FOPDT under a PID) - tune kp, ki, kd on a set-point step up and back
machine: fopdt-pid
driver:
  sim:
    plant: fopdt-pid
    # the simulated process: K = 1 %/%, tau = 10 s, theta = 2 s (docs/machines/fopdt-pid.md)
    options: {gain: 1.0, time_constant: 10.0, dead_time: 2.0, step: 10.0}
parameters:
  # Bounds are the safe envelope of each gain: the learner never writes outside them.
  # The baseline is the loop's current, known-good tuning: measured first, restored last.
  # Here: up to about twice the gains of the classical rules for this process.
  kp: {low: 0.1, high: 5.0, baseline: 1.0, unit: "%/%", doc: proportional gain}
  ki: {low: 0.0, high: 0.6, baseline: 0.1, unit: "%/(% s)", doc: integral gain}
  kd: {low: 0.0, high: 5.0, baseline: 0.0, unit: "% s/%", doc: derivative gain}
signals:
  pv: {unit: "%", low: 0.0, high: 100.0}   # envelope: a reading outside aborts the trial
  sp: {unit: "%"}
  u: {unit: "%"}
  iae: {unit: "% s"}
  overshoot: {}
  done: {}
trial:
  settle: 20.0           # let the loop come to rest after new gains are written
  duration: 125.0        # the step test: 60 s up, 60 s back
  sample_rate: 2         # recording rate; the controller itself scans every 0.1 s
  end_when:
    - {signal: done, above: 0.5}
reward:
  # trade tracking error against overshoot: 1 % of overshoot (of the step) costs as much as
  # 1 % s of integrated error; the plant accumulates both over the trial
  terms:
    - {metric: final, signal: iae, weight: -1.0}
    - {metric: final, signal: overshoot, weight: -100.0}
  failed: -1000.0        # an aborted trial (pv out of its envelope) scores worse than any
learner:
  type: carla-budget    # the default learner, its defaults (docs/algorithms.md)
stop:
  trials: 300
seed: 0
