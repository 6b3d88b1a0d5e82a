"""Agent runtime pieces: config, fixed-rate loop, state machine, failsafes, plug-in interfaces.

:mod:`onboard.agent` wires them to the MAVLink link and the zenoh bus.
"""
