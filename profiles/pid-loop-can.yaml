# PID gains of a process loop on a CAN drive that runs its own PID: the CAN twin of
# pid-loop.yaml, a template to copy onto a real controller (docs/profiles.md, "Tuning a
# loop of your own"). The gains and the set-point are command frames, the process value,
# the output and the working set-point a status frame the drive sends (maps/pid-loop.dbc).
#
# A CAN command cannot be read back, so carlatune cannot read what the drive holds before
# the run: on every way out it puts back the parameters' baselines and `safety.restore`
# below. Set them to what the drive holds now.
name: pid-loop-can
description: PID gains of a process loop on a CAN drive - kp, ki, kd on a set-point step up and back
machine: pid-loop-sim          # what a plain `carlatune dry-run pid-loop-can` simulates
driver:
  can:
    map: maps/pid-loop.can.yaml      # the bus, the DBC and which frames are commands
parameters:
  # low/high: the range the learner may try, inside the DBC signals' min/max. baseline:
  # the tuning the drive holds now, known to work: the first trial measures it, and the
  # run puts it back at the end. max_step: the largest change of kp in one write; a
  # larger move between trials is ramped, so the loop never sees a bump.
  kp: {low: 0.2, high: 5.0, baseline: 1.0, max_step: 1.0, unit: "%/%", doc: proportional gain}
  ki: {low: 0.0, high: 1.0, baseline: 0.1, unit: "1/s", doc: integral gain}
  kd: {low: 0.0, high: 3.0, baseline: 0.0, unit: "s", doc: derivative gain}
signals:
  pv: {unit: "%", low: 0.0, high: 95.0}   # envelope: a reading outside it aborts the trial
  sp: {read: sp_active, unit: "%"}        # the set-point the drive reports working to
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
  # costs, so negative weights; the reward is their sum (larger is better)
  terms:
    # the tracking error of both steps, in % s
    - {metric: iae, signal: pv, reference: sp, weight: -1.0}
    # the step up's overshoot past 60 %, as a fraction of the step: 10 % of overshoot
    # costs as much as 2 % s of error
    - {metric: overshoot, signal: pv, setpoint: 60.0, after: 2.0, weight: -20.0}
    # the integral of u squared: most of it is the output that holds the operating point,
    # the same for every tuning; what differs is the swing of an aggressive loop, which
    # this weight makes cost about as much as its overshoot
    - {metric: effort, signal: u, weight: -0.001}
  failed: -1000.0        # an aborted or failed trial scores worse than any finished one
learner:
  type: carla-budget
safety:
  watchdog: 2.0          # s: a reading slower than this (a silent drive) ends the run
  max_failures: 3        # failed trials in a row that end the run
  restore:
    sp: 50.0             # the set-point put back at the end: the drive's operating point
stop:
  trials: 30
seed: 0
