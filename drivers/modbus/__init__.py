"""Modbus TCP and RTU driver (pymodbus): register maps, codecs and the driver itself."""
