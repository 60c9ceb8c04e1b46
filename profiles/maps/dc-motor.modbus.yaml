# dc-motor: generated from the plant's channels (carlatune.drivers.serve.maps);
# regenerate with `python tools/generate_profiles.py`, do not edit.
machine: dc-motor
url: tcp://127.0.0.1:5020
device_id: 1
channels:
  k1:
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
    high: 50.0
    description: feedback gain on angle
  k2:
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
    high: 5.0
    description: feedback gain on speed
  start:
    table: holding
    address: 4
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
  angle:
    table: input
    address: 0
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: rad
    access: r
    low: 0.0
    high: 6.283185307179586
    description: state angle
  speed:
    table: input
    address: 2
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: rad/s
    access: r
    low: -50.26548245743669
    high: 50.26548245743669
    description: state speed
  voltage:
    table: input
    address: 4
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: V
    access: r
    low: -10.0
    high: 10.0
    description: control effort applied in the last step
  cost:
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
    description: episode cost so far (eq 7.2 summed, penalties)
  steps:
    table: input
    address: 8
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: ''
    access: r
    low: 0.0
    high: 160.0
    description: decision steps of this episode
  done:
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
    description: 1 once the current trial is over (0 before the first)
