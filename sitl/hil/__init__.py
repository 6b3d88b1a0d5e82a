"""Hardware in the loop: the plant as a PX4 simulator (PX4's simulator MAVLink API)."""
