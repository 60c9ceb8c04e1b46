# The wire winding machine of the dissertation (section 6.2.3), flat flanges: two agents
# learn the turning points of the traverse at the left and the right flange. Stationary.
name: wire-winder
description: Wire winder, flat flanges (thesis 6.2.3) - turning points at both flanges, a stationary optimum
machine: wire-winder
driver:
  sim:
    plant: wire-winder
    options: {flange: flat}
parameters:
  # the thesis's action: the distance from the centre of the bobbin to the turning point;
  # bounds from the flange position (50 mm) known to within a millimetre or two
  left_turn: {low: 48.5, high: 51.5, baseline: 49.5, unit: mm, doc: turning point at the left flange}
  right_turn: {low: 48.5, high: 51.5, baseline: 49.5, unit: mm, doc: turning point at the right flange}
signals:
  traverse: {unit: mm}
  dp_left: {unit: mm}
  dp_right: {unit: mm}
  edge_left: {unit: mm}
  edge_right: {unit: mm}
  layer: {}
  done: {}
trial:
  duration: 100.0        # one double stroke (two layers) takes about 40 s
  sample_rate: 2         # the plant's step, 0.5 s
  end_when:
    - {signal: done, above: 0.5}
reward:
  # the thesis gives each agent r = -dp of its own flange; the two agents here share one
  # reward, the sum of the two (a team with a common interest, section 5.4)
  terms:
    - {metric: final, signal: dp_left, weight: -1.0}
    - {metric: final, signal: dp_right, weight: -1.0}
learner:
  # the default learner with a fixed spreading rate (spread_end = spread: the optimum may
  # move, so the exploration must not die out) and a learning rate of 1.0, as on the round
  # bobbin (docs/machines/wire-winder.md); the thesis's settings are type: carla, options
  # {spread_min: 0.02, bias: up}
  type: carla-budget
  options:
    spread_end: 0.03
    spread: 0.03
    alpha: 1.0
    # no model draws: the optimum moves as the bobbin fills, and a fit of the past layers
    # points to where it was
    model_share: 0
stop:
  trials: 300            # one bobbin: 600 layers
seed: 0
