# tractor: generated from the plant's channels (carlatune.drivers.serve.maps);
# regenerate with `python tools/generate_profiles.py`, do not edit.
machine: tractor
url: tcp://127.0.0.1:5020
device_id: 1
channels:
  kp:
    table: holding
    address: 0
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: rad/m
    access: rw
    low: 0.0
    high: 5.0
    description: proportional gain on the lateral error
  kd:
    table: holding
    address: 2
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: rad s/m
    access: rw
    low: 0.0
    high: 10.0
    description: derivative gain on the error's rate
  ki:
    table: holding
    address: 4
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: rad/(m s)
    access: rw
    low: 0.0
    high: 2.0
    description: integral gain on the error's integral
  slip:
    table: holding
    address: 6
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: ''
    access: rw
    low: 0.05
    high: 1.5
    description: slip factor the feed-forward assumes (eq 6.13)
  start:
    table: holding
    address: 8
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: ''
    access: rw
    low: 0.0
    high: 1.0
    description: a rising edge begins a trial
  x:
    table: input
    address: 0
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: m
    access: r
    low: -25.0
    high: 25.0
    description: east position (GPS)
  y:
    table: input
    address: 2
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: m
    access: r
    low: -86.8465843842649
    high: 86.8465843842649
    description: north position (GPS)
  heading:
    table: input
    address: 4
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: rad
    access: r
    low: -3.141592653589793
    high: 3.141592653589793
    description: heading, counter-clockwise from east
  error:
    table: input
    address: 6
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: m
    access: r
    low: -10.0
    high: 10.0
    description: lateral distance to the reference, positive to the left
  error_rate:
    table: input
    address: 8
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: m/s
    access: r
    low: -2.0
    high: 2.0
    description: rate of the lateral error
  error_int:
    table: input
    address: 10
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: m s
    access: r
    low: -20.0
    high: 20.0
    description: the controller's integral of the error
  heading_error:
    table: input
    address: 12
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: rad
    access: r
    low: -3.141592653589793
    high: 3.141592653589793
    description: heading relative to the path
  steer:
    table: input
    address: 14
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: deg
    access: r
    low: -35.0
    high: 35.0
    description: front wheel angle, positive to the right
  steer_command:
    table: input
    address: 16
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: deg
    access: r
    low: -35.0
    high: 35.0
    description: the controller's steering command
  turn:
    table: input
    address: 18
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: ''
    access: r
    low: -1.0
    high: 1.0
    description: +1 on the left loop of the eight, -1 on the right
  progress:
    table: input
    address: 20
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: ''
    access: r
    low: 0.0
    high: 1.0
    description: fraction of the current turn driven
  cost:
    table: input
    address: 22
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: m
    access: r
    low: -10.0
    high: 10.0
    description: mean |error| of the trial minus |error| at its beginning (-eq 6.15)
  area:
    table: input
    address: 24
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: m^2
    access: r
    low: 0.0
    description: area between path and reference this trial
  recoveries:
    table: input
    address: 26
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: ''
    access: r
    low: 0.0
    description: times the operator brought the tractor back (lost, or a turn too
      long)
  done:
    table: input
    address: 28
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: ''
    access: r
    low: 0.0
    high: 1.0
    description: 1 once the current trial is over (0 before the first)
  curvature:
    table: input
    address: 30
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: 1/m
    access: r
    low: -0.06666666666666667
    high: 0.06666666666666667
    description: curvature of the reference here, positive to the left
