"""Drivers: one interface to every machine, whatever the medium (simulated plant, Modbus, CAN).

Installed as ``carlatune.drivers``. See :mod:`carlatune.drivers.base` for the interface and
:mod:`carlatune.drivers.registry` for how a profile's driver name becomes a class.
"""
