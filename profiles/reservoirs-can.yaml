# generated from reservoirs.yaml by tools/generate_profiles.py, with the driver section
# of the machine served over CAN (`carlatune serve`); regenerate with
# `python tools/generate_profiles.py`, do not edit.
# The hydrologic problem of the dissertation (section 6.2.4): two provinces choose the target
# levels of their reservoirs; ESCARLA explores phase after phase so that the team finds one
# equilibrium and then another (thesis Table 6.3).
name: reservoirs-can
description: Water reservoirs (thesis 6.2.4) - two agents choose target levels, ESCARLA - over CAN
machine: reservoirs
driver:
  can:
    map: maps/reservoirs.can.yaml   # `carlatune serve reservoirs --can` listens where it points
parameters:
  target1: {low: 0.0, high: 1.0, baseline: 0.5, unit: "", doc: "target level of reservoir 1 (0 empty, 1 full)"}
  target2: {low: 0.0, high: 1.0, baseline: 0.5, unit: "", doc: target level of reservoir 2}
signals:
  level1: {}
  level2: {}
  cost: {}
  done: {}
trial:
  duration: 55.0         # 50 time units from random levels (thesis)
  sample_rate: 1
  end_when:
    - {signal: done, above: 0.5}
reward:
  # the negated common cost of the episode: eq 6.16 transfers and the external source
  terms:
    - {metric: final, signal: cost, weight: -1.0}
learner:
  type: escarla
  options:
    # two phases (Table 6.3); a phase ends when both agents reach convergence 0.98 or after
    # 5000 trials. alpha 1 (the thesis's is 0.1) and a bell that keeps its mass as it
    # narrows (Alg 5.3 line 19 as printed) make a phase converge within that; the excluded
    # interval is moved onto where the phase converged, not where its covariance peaked
    # (why each: docs/machines/reservoirs.md)
    max_phases: 2
    max_phase_trials: 5000
    conv_stp: 0.98
    alpha: 1.0
    mass_spread: initial
    cov_window: 50
    interval_rule: moved
stop:
  trials: 10200              # two phases of at most 5000 trials each, then the selected action
  convergence: 1.0           # ESCARLA's reaches 1 when its last phase ends: stop there
seed: 0
