# The simulated drive of the pid-loop templates: a process under the drive's own PID (the
# process plant, docs/machines/process.md). `carlatune dry-run pid-loop` and
# `carlatune dry-run pid-loop-can` run against it, and `carlatune serve pid-loop-sim
# --modbus` (or `--can`) serves it with the templates' register map and DBC, so that
# `carlatune run pid-loop` can be tried end to end with no drive at hand. The trial and
# reward are the templates'.
name: pid-loop-sim
description: PID gains of a process loop on a simulated drive - kp, ki, kd on a set-point step up and back
machine: process
driver:
  sim:
    plant: process
    options:
      model: sopdt             # K e^(-L s) / ((T1 s + 1)(T2 s + 1))
      K: 2.0                   # process gain: % of pv per % of output
      T1: 5.0                  # the two lags, s
      T2: 1.0
      L: 0.5                   # dead time, s
      noise: 0.05              # measurement noise: standard deviation, % of pv
      setpoint: 50.0           # the operating point, where the loop rests before the run
      gains: {kp: 1.0, ki: 0.1, kd: 0.0}   # what the drive holds before the run
      limits: {pv: [0.0, 100.0]}           # the transmitter's range: pv saturates there
      # the drive reports its working set-point, and has a manual mode: `mode` (0
      # automatic, 1 manual) and `u_manual`, the output it holds in manual, for
      # `carlatune identify --bump`
      channels: {sp_active: sp_active, mode: mode, u_manual: u_manual}
parameters:
  # low/high: the range the learner may try. baseline: the tuning the drive holds, known
  # to work: the first trial measures it. max_step: the largest change of kp in one write.
  kp: {low: 0.2, high: 5.0, baseline: 1.0, max_step: 1.0, unit: "%/%", doc: proportional gain}
  ki: {low: 0.0, high: 1.0, baseline: 0.1, unit: "1/s", doc: integral gain}
  kd: {low: 0.0, high: 3.0, baseline: 0.0, unit: "s", doc: derivative gain}
signals:
  pv: {unit: "%", low: 0.0, high: 95.0}   # envelope: a reading outside it aborts the trial
  sp: {unit: "%"}        # the set-point, read back
  u: {unit: "%"}         # the controller output, for the effort term
trial:
  start: null            # the drive runs its own loop: a trial needs no start edge
  settle: 10.0           # s the loop runs on the new gains before the recording
  duration: 42.0         # s recorded
  sample_rate: 5         # samples per second
  excitation:            # s after the recording starts; 50 % is the operating point
    - {at: 2.0, write: {sp: 60.0}}    # the step up
    - {at: 22.0, write: {sp: 50.0}}   # and back, where the next trial starts from
reward:
  # as the templates: tracking error, the step up's overshoot, the output's effort
  terms:
    - {metric: iae, signal: pv, reference: sp, weight: -1.0}
    - {metric: overshoot, signal: pv, setpoint: 60.0, after: 2.0, weight: -20.0}
    - {metric: effort, signal: u, weight: -0.001}
  failed: -1000.0
learner:
  type: carla-budget
safety:
  watchdog: 2.0
  max_failures: 3
stop:
  trials: 30
seed: 0
