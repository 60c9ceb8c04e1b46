# fopdt-pid: generated from the plant's channels (carlatune.drivers.serve.maps);
# regenerate with `python tools/generate_profiles.py`, do not edit.
machine: fopdt-pid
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
    unit: '%/%'
    access: rw
    low: 0.0
    high: 20.0
    description: proportional gain
  ki:
    table: holding
    address: 2
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: '%/(% s)'
    access: rw
    low: 0.0
    high: 5.0
    description: integral gain
  kd:
    table: holding
    address: 4
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: '% s/%'
    access: rw
    low: 0.0
    high: 50.0
    description: derivative gain
  setpoint:
    table: holding
    address: 6
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: '%'
    access: rw
    low: 0.0
    high: 90.0
    description: operating point of the step test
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
  pv:
    table: input
    address: 0
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: '%'
    access: r
    low: 0.0
    high: 100.0
    description: process value (transmitter range)
  sp:
    table: input
    address: 2
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: '%'
    access: r
    low: 0.0
    high: 100.0
    description: set-point
  u:
    table: input
    address: 4
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: '%'
    access: r
    low: 0.0
    high: 100.0
    description: controller output
  error:
    table: input
    address: 6
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: '%'
    access: r
    low: -100.0
    high: 100.0
    description: set-point minus process value
  iae:
    table: input
    address: 8
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: '% s'
    access: r
    low: 0.0
    description: integral of |error| over this trial
  overshoot:
    table: input
    address: 10
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: ''
    access: r
    low: 0.0
    description: largest overshoot of this trial, as a fraction of the step
  elapsed:
    table: input
    address: 12
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: s
    access: r
    low: 0.0
    high: 120.0
    description: time since the trial's start
  done:
    table: input
    address: 14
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
