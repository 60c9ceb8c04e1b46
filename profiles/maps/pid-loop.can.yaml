# CAN settings of a drive that runs its own PID loop: a template. Copy it (and the DBC) next
# to your copy of pid-loop-can.yaml and replace the bus and the DBC with your drive's
# (docs/drivers.md, "CAN"). `carlatune serve pid-loop-sim --can` serves this very layout.
#
# pid-loop.dbc: the gains (PID_Gains, 0x310), the set-point (PID_Setpoint, 0x311) and the
# manual mode with its output (PID_Manual, 0x312) are commands, unsigned 16-bit in
# hundredths (ki in thousandths, the mode 0 or 1); the drive sends PID_Status
# (0x390) every 50 ms: the process value, its output and the working set-point, signed
# 16-bit in hundredths. A command cannot be read back, which is why the drive reports the
# set-point it works to.
interface: udp_multicast       # your adapter's python-can interface: socketcan, pcan, kvaser, ...
channel: 239.74.163.2          # and its channel: can0, PCAN_USBBUS1, ...
bus_options:
  port: 43113
dbc: pid-loop.dbc
commands:                      # frames carlatune sends; every other frame is received
  PID_Gains: {}                # sent on each write ({period: 0.1} for a drive with a
  PID_Setpoint: {}             # command timeout, which wants them repeated)
  PID_Manual: {}               # the manual mode (identify --bump needs it read back:
                               # a Modbus drive's holding registers, not a CAN command)
stale_after: 0.5               # s: an older status is refused (the drive has gone silent)
