# generated from tractor.yaml by tools/generate_profiles.py, with the driver section
# of the machine served over CAN (`carlatune serve`); regenerate with
# `python tools/generate_profiles.py`, do not edit.
# The autonomous tractor of the dissertation (section 6.2.2): learn the slip factor kT; the
# PID gains follow from it by eq 6.14 and the feed-forward of eq 6.13 uses it too. One trial
# is one turn of the eight-shaped reference.
name: tractor-can
description: Tractor (thesis 6.2.2) - learn the slip factor, PID gains derived by eq 6.14 - over CAN
machine: tractor
driver:
  can:
    map: maps/tractor.can.yaml   # `carlatune serve tractor --can` listens where it points
parameters:
  slip:
    low: 0.05            # the thesis tries slip factors from 0 to 1
    high: 1.0
    baseline: 0.5        # the machine's own nominal setting
    unit: ""
    doc: slip factor kT the controller assumes (written to the feed-forward, eq 6.13)
derived:
  gains:
    using: tractor-slip-gains
    # Kd_eq (the aggressiveness) and the machine's constants; not learned (thesis)
    options: {kd_eq: 5.0, speed: 2.0, wheelbase: 2.5}
    writes: {kp: kp, kd: kd, ki: ki}
signals:
  error: {unit: m}
  steer: {unit: deg}
  cost: {unit: m}
  area: {unit: "m^2"}
  done: {}
trial:
  duration: 200.0        # one turn takes 87 s; a lost tractor ends the trial after two
  sample_rate: 5         # the thesis's sampling time, 0.2 s
  end_when:
    - {signal: done, above: 0.5}
reward:
  # eq 6.15: |y_k0| - mean |y| over the turn; the plant accumulates it as cost
  terms:
    - {metric: final, signal: cost, weight: -1.0}
learner:
  # the default learner, its spreading rate ending at 0.01 of the range: the policy keeps
  # moving enough to follow the reward's slope under the GPS noise
  # (docs/machines/tractor.md); the thesis's CARLA+ is type: carla, options {}
  type: carla-budget
  options: {spread_end: 0.01}
stop:
  trials: 200            # turns: the budget `carlatune bench machines` scores it at
seed: 0
