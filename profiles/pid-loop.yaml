# PID gains of a process loop on a Modbus drive that runs its own PID: a template to copy
# onto a real controller (docs/profiles.md, "Tuning a loop of your own"). The drive holds
# the gains and the set-point in registers and reports the process value and its output;
# carlatune writes the gains, lets the loop settle, steps the set-point up and back, and
# scores the recorded process value against the recorded set-point. No start input, done
# flag or cost register: a real drive has none.
#
# To use it: copy this file and maps/pid-loop.modbus.yaml, edit the map to your drive's
# registers, set the bounds and baselines below for your loop, rehearse with
# `carlatune dry-run my-loop.yaml --model fopdt:K=...,T=...,L=...` and tune with
# `carlatune run my-loop.yaml`.
name: pid-loop
description: PID gains of a process loop on a Modbus drive - kp, ki, kd on a set-point step up and back
machine: pid-loop-sim          # what a plain `carlatune dry-run pid-loop` simulates
driver:
  modbus:
    map: maps/pid-loop.modbus.yaml   # the drive's address and registers
parameters:
  # low/high: the range the learner may try, inside what the drive accepts (the map's
  # limits). baseline: the tuning the drive holds now, known to work: the first trial
  # measures it. Whatever the drive holds when the run starts is read first and put back
  # on every way out. max_step: the largest change of kp in one write; a larger move
  # between trials is ramped, so the loop never sees a bump.
  kp: {low: 0.2, high: 5.0, baseline: 1.0, max_step: 1.0, unit: "%/%", doc: proportional gain}
  ki: {low: 0.0, high: 1.0, baseline: 0.1, unit: "1/s", doc: integral gain}
  kd: {low: 0.0, high: 3.0, baseline: 0.0, unit: "s", doc: derivative gain}
signals:
  pv: {unit: "%", low: 0.0, high: 95.0}   # envelope: a reading outside it aborts the trial
  sp: {unit: "%"}        # the set-point, read back from its register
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
  # owner: owner         # a spare register of the map for the run's ownership token,
  #                      # read back before each trial: another program writing the drive
  #                      # stops the run (docs/safety.md)
identify:
  # `carlatune identify pid-loop --bump`: the loop identified open, not by a set-point
  # step: the drive's manual output set to the output it holds, the drive switched to
  # manual, held there, and its output bumped (docs/commissioning.md). Both channels are
  # read first and put back (the mode first), so both must read back (holding registers).
  # Delete this section if your drive has no manual mode in its registers.
  bump:
    mode: mode           # the channel that switches the drive to manual (the map's mode)
    manual: 1            # its value for manual
    output: u_manual     # the output the drive holds in manual (the map's u_manual)
    size: 10.0           # % of output added to what the drive holds: pv moves K times that
    hold: 5.0            # s recorded in manual before the bump: the loop must be at rest
stop:
  trials: 30
seed: 0
