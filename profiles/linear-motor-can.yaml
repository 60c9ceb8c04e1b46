# generated from linear-motor.yaml by tools/generate_profiles.py, with the driver section
# of the machine served over CAN (`carlatune serve`); regenerate with
# `python tools/generate_profiles.py`, do not edit.
# The linear motor of the dissertation (section 6.2.1), time task: punch the mass so that
# it passes the sensor at t0 = 0.23 s after the start of the stroke. The thesis does not give
# t0; 0.23 s makes the mass pass the sensor while still sliding fast (stroke about 0.58),
# where the firing time depends gradually on the stroke and little on the friction (thesis
# Fig 6.8: the time task's reward "changes more gradually around the optimal action").
name: linear-motor-can
description: Linear motor, time task (thesis 6.2.1) - stroke length so the mass passes the sensor at 0.23 s - over CAN
machine: linear-motor
driver:
  can:
    map: maps/linear-motor.can.yaml   # `carlatune serve linear-motor --can` listens where it points
parameters:
  stroke:
    low: 0.0
    high: 1.0
    baseline: 0.5
    unit: ""
    doc: motor stroke length, normalized (the thesis's action)
signals:
  position: {unit: m}
  sensor: {}
  first_fire_time: {unit: s}
  done: {}
trial:
  duration: 4.0          # the thesis's 4 s window
  sample_rate: 25
  end_when:
    - {signal: done, above: 0.5}
reward:
  # r = exp(-c (t - t0)^2), c = 1000, t the first firing time (the window's length,
  # hence reward 0, when the sensor never fires)
  terms:
    - {metric: final, signal: first_fire_time, transform: gaussian, target: 0.23, c: 1000}
learner:
  # the default learner, its defaults (docs/algorithms.md); the thesis's CARLA is
  # type: carla, options {alpha: 0.8, spread: 0.25} (docs/machines/linear-motor.md)
  type: carla-budget
stop:
  trials: 150
seed: 0
