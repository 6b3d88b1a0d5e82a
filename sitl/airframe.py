"""The quadrotor airframe both sides of the simulator interface agree on
(like PX4's ``quad_x`` geometry, which the simulator and the autopilot's
mixer both use): rotor positions and spin directions in PX4's motor order."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["quad_rotor_layout"]


def quad_rotor_layout(arm_length: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotor positions (4, 3) in the body frame (FLU) and yaw-torque signs (4,).

    PX4 quad-X motor order (``quad_x`` geometry, FRD): 1 front-right CCW,
    2 rear-left CCW, 3 front-left CW, 4 rear-right CW (ArduPilot's quad-X
    numbering is the same). A CCW rotor (seen from above) pushes the body
    about -z (FLU), so its yaw-torque sign is -1.
    """
    a = arm_length / math.sqrt(2.0)
    pos = np.array([[a, -a, 0.0], [-a, a, 0.0], [a, a, 0.0], [-a, -a, 0.0]])
    spin = np.array([-1.0, -1.0, 1.0, 1.0])
    return pos, spin
