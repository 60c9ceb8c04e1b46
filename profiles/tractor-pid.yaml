# The autonomous tractor of the dissertation (section 6.2.2) with three agents tuning the
# PID gains Kp, Kd, Ki directly (no model of the slip): the harder problem the slip factor
# derivation avoids. The feed-forward keeps the machine's nominal slip.
name: tractor-pid
description: Tractor (thesis 6.2.2) - three agents tune Kp, Kd and Ki directly
machine: tractor
driver:
  sim:
    plant: tractor
parameters:
  # ranges round the eq 6.14 gains (slip 0.6: kp 0.5, kd 1.25, ki 0.067), wide enough for
  # the stronger feedback a loop driven with the nominal feed-forward needs
  # (docs/machines/tractor.md); the baseline is the eq 6.14 tuning for the machine's
  # nominal slip, 0.5
  kp: {low: 0.1, high: 2.0, baseline: 0.4167, unit: rad/m, doc: proportional gain}
  kd: {low: 0.5, high: 5.0, baseline: 1.25, unit: rad s/m, doc: derivative gain}
  ki: {low: 0.0, high: 0.5, baseline: 0.0463, unit: rad/(m s), doc: integral gain}
signals:
  error: {unit: m}
  steer: {unit: deg}
  cost: {unit: m}
  area: {unit: "m^2"}
  done: {}
trial:
  duration: 200.0
  sample_rate: 5
  end_when:
    - {signal: done, above: 0.5}
reward:
  terms:
    - {metric: final, signal: cost, weight: -1.0}
learner:
  type: carla-budget    # the default learner (docs/algorithms.md)
  options:
    # no search from the baseline: a turn's reward is noisy, so the search's best trial is
    # the luckiest turn, and the densities settle around it instead of exploring the gains
    # far from the nominal tuning (docs/machines/tractor.md)
    local_start: false
stop:
  trials: 200            # turns: the budget `carlatune bench machines` scores it at
seed: 0
