# double-integrator: generated from the plant's channels (carlatune.drivers.serve.maps);
# regenerate with `python tools/generate_profiles.py`, do not edit.
machine: double-integrator
interface: udp_multicast
channel: 239.74.163.2
bus_options:
  port: 43113
dbc: double-integrator.dbc
commands:
  Command1: {}
  Command2: {}
stale_after: 0.5
