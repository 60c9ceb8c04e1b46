"""Simulated plants of the dissertation's machines, and the driver that adapts them."""
