"""The built-in PX4-like autopilot of one quadrotor (a client of the plant's
simulator interface, :mod:`sitl.simapi`) and its MAVLink offboard endpoint."""
