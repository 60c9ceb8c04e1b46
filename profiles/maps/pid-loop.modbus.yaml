# Register map of a drive that runs its own PID loop: a template. Copy it next to your copy
# of pid-loop.yaml and replace the address, every register's address, type, word order and
# scale with those of your drive's manual (docs/drivers.md, "Register maps"). `carlatune serve
# pid-loop-sim --modbus` serves this very map, so a copy left unchanged can be rehearsed.
#
# Gains and set-point: float32 holding registers, two words each, most significant word
# first (word_order: little for a drive that sends the low word first). Readings: signed
# 16-bit input registers in hundredths of a percent (raw 5012 = 50.12 %).
# where the drive listens: tcp://HOST:PORT, or rtu:/dev/ttyUSB0?baudrate=19200&parity=E
url: tcp://127.0.0.1:5020
device_id: 1                   # its unit id
channels:
  # low/high: what the drive accepts; carlatune refuses to write outside them
  kp: {table: holding, address: 0, type: float32, word_order: big, byte_order: big,
       low: 0.0, high: 100.0, unit: "%/%", description: proportional gain}
  ki: {table: holding, address: 2, type: float32, word_order: big, byte_order: big,
       low: 0.0, high: 10.0, unit: "1/s", description: integral gain}
  kd: {table: holding, address: 4, type: float32, word_order: big, byte_order: big,
       low: 0.0, high: 100.0, unit: "s", description: derivative gain}
  sp: {table: holding, address: 6, type: float32, word_order: big, byte_order: big,
       low: 0.0, high: 100.0, unit: "%", description: set-point}
  # a spare register the drive does not use: a run can keep its ownership token there
  # (safety.owner: owner, docs/safety.md); delete it if your drive has none
  owner: {table: holding, address: 8, type: uint16, access: rw, low: 0, high: 65535,
          description: spare (the tuner's ownership token)}
  # the drive's manual mode, for `carlatune identify --bump` (identify.bump in the
  # profile); delete both if your drive has none, or the profile does not name them
  mode: {table: holding, address: 9, type: uint16, low: 0, high: 1,
         description: "operating mode (0 automatic, 1 manual)"}
  u_manual: {table: holding, address: 10, type: float32, word_order: big, byte_order: big,
             low: 0.0, high: 100.0, unit: "%", description: the output held in manual mode}
  pv: {table: input, address: 0, type: int16, scale: 0.01, unit: "%",
       description: process value}
  u: {table: input, address: 1, type: int16, scale: 0.01, unit: "%",
      description: controller output}
  sp_active: {table: input, address: 2, type: int16, scale: 0.01, unit: "%",
              description: working set-point (the set-point the loop works to now)}
