# tractor: generated from the plant's channels (carlatune.drivers.serve.maps);
# regenerate with `python tools/generate_profiles.py`, do not edit.
machine: tractor
interface: udp_multicast
channel: 239.74.163.2
bus_options:
  port: 43113
dbc: tractor.dbc
commands:
  Command1: {}
  Command2: {}
  Command3: {}
stale_after: 0.5
