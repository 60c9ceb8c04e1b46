# The linear motor of the dissertation (section 6.2.1), position task: punch the mass so
# that it comes to rest with its 1 cm element in front of the sensor, which then fires for
# the rest of the 4 s window.
name: linear-motor-position
description: Linear motor, position task (thesis 6.2.1) - stroke length so the sensor fires as long as possible
machine: linear-motor
driver:
  sim:
    plant: linear-motor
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
  fire_fraction: {}
  done: {}
trial:
  duration: 4.2          # the thesis's 4 s window, and a margin for the plant's done
  sample_rate: 25
  end_when:
    - {signal: done, above: 0.5}
reward:
  # the fraction of the 4 s window during which the sensor fires (thesis)
  terms:
    - {metric: final, signal: fire_fraction}
learner:
  # the default learner, its spreading rate ending narrower than the needle (the strokes
  # where the mass stops in front of the sensor, about 0.005 wide) so that the policy ends
  # on it rather than beside it (docs/machines/linear-motor.md)
  type: carla-budget
  options:
    spread_end: 0.002
stop:
  trials: 300            # the budget `carlatune bench machines` scores it at
seed: 0
