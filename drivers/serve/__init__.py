"""Serving a simulated plant over a real protocol (Modbus TCP/RTU, CAN), in wall-clock time."""
