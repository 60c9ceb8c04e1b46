# generated from reservoirs.yaml by carlatune.drivers.serve.profiles, with the driver
# section of the machine served over CAN (`carlatune serve`); regenerate with
# `python -m carlatune.drivers.serve.profiles`, do not edit.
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
    max_phases: 2            # Table 6.3 reports two phases
    max_phase_trials: 300    # so that a run ends its phases even when one does not converge
    cov_window: 50
stop:
  trials: 700                # two phases of at most 300, then the selected action
seed: 0
