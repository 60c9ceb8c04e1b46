# wire-winder: generated from the plant's channels (carlatune.drivers.serve.maps);
# regenerate with `python tools/generate_profiles.py`, do not edit.
machine: wire-winder
url: tcp://127.0.0.1:5020
device_id: 1
channels:
  left_turn:
    table: holding
    address: 0
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: mm
    access: rw
    low: 45.0
    high: 55.0
    description: distance from the centre to the left turn
  right_turn:
    table: holding
    address: 2
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: mm
    access: rw
    low: 45.0
    high: 55.0
    description: distance from the centre to the right turn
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
  traverse:
    table: input
    address: 0
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: mm
    access: r
    low: -55.0
    high: 55.0
    description: position of the traverse (left negative)
  dp_left:
    table: input
    address: 2
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: mm
    access: r
    low: -300.0
    high: 300.0
    description: sensed flatness at the left turn (Fig 6.17)
  dp_right:
    table: input
    address: 4
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: mm
    access: r
    low: -300.0
    high: 300.0
    description: sensed flatness at the right turn
  edge_left:
    table: input
    address: 6
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: mm
    access: r
    low: -300.0
    high: 300.0
    description: true flatness of the last sensor_zone mm at the left flange, at its
      turn
  edge_right:
    table: input
    address: 8
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: mm
    access: r
    low: -300.0
    high: 300.0
    description: true flatness of the last sensor_zone mm at the right flange, at
      its turn
  layer:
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
    high: 600.0
    description: layers wound on this bobbin
  left_flange:
    table: input
    address: 12
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: mm
    access: r
    low: 50.0
    high: 53.0
    description: distance from the centre to the left flange
  right_flange:
    table: input
    address: 14
    type: float32
    word_order: big
    byte_order: big
    scale: 1.0
    offset: 0.0
    unit: mm
    access: r
    low: 50.0
    high: 53.0
    description: distance from the centre to the right flange
  done:
    table: input
    address: 16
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
