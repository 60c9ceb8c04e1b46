# linear-motor: generated from the plant's channels (carlatune.drivers.serve.maps);
# regenerate with `python tools/generate_profiles.py`, do not edit.
machine: linear-motor
url: tcp://127.0.0.1:5020
device_id: 1
channels:
  stroke:
    table: holding
    address: 0
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: ''
    access: rw
    low: 0.0
    high: 1.0
    description: stroke length, normalized (thesis action)
  start:
    table: holding
    address: 2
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
  position:
    table: input
    address: 0
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: m
    access: r
    low: 0.0
    high: 1.5
    description: position of the mass on the guide
  velocity:
    table: input
    address: 2
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: m/s
    access: r
    low: 0.0
    high: 4.0
    description: speed of the mass
  motor:
    table: input
    address: 4
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: ''
    access: r
    low: 0.0
    high: 1.0
    description: 1 while the motor pushes
  sensor:
    table: input
    address: 6
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: ''
    access: r
    low: 0.0
    high: 1.0
    description: 1 if the sensor fired during the last step
  first_fire_time:
    table: input
    address: 8
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: s
    access: r
    low: 0.0
    high: 4.0
    description: time from start to the first firing (the window's length if none
      yet)
  fire_fraction:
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
    high: 1.0
    description: fraction of the window during which the sensor has fired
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
    high: 4.0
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
