"""CAN driver (python-can and cantools): signals and commands by name from a DBC file."""
