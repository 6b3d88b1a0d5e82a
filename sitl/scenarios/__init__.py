"""Scenarios flown in the simulator (criteria computed from ground truth)."""
