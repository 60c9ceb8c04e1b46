# generated from dc-motor.yaml by tools/generate_profiles.py, with the driver section
# of the machine served over CAN (`carlatune serve`); regenerate with
# `python tools/generate_profiles.py`, do not edit.
# The DC motor of the dissertation (section 7.1.2, Busoniu et al. 2010), as a gain-tuning
# problem: turn the shaft from 0 to pi; the learner tunes the gains of u = -K (x - x_g) once
# per episode; the reward is the negated episode cost of eq 7.2 (Q = diag(5, 0.01),
# R = 0.01). The best linear policy is the LQR, the reference `carlatune bench machines`
# scores against.
name: dc-motor-can
description: DC motor (thesis 7.1.2) - tune state-feedback gains per episode - over CAN
machine: dc-motor
driver:
  can:
    map: maps/dc-motor.can.yaml   # `carlatune serve dc-motor --can` listens where it points
parameters:
  k1: {low: 0.0, high: 50.0, baseline: 5.0, unit: V/rad, doc: feedback gain on the angle}
  k2: {low: 0.0, high: 5.0, baseline: 0.5, unit: V s/rad, doc: feedback gain on the speed}
signals:
  angle: {unit: rad}
  speed: {unit: rad/s}
  voltage: {unit: V}
  cost: {}
  done: {}
trial:
  duration: 0.85         # one episode: 160 steps of 5 ms
  sample_rate: 200
  end_when:
    - {signal: done, above: 0.5}
reward:
  terms:
    - {metric: final, signal: cost, weight: -1.0}
learner:
  type: carla
  options: {}
stop:
  trials: 300
seed: 0
