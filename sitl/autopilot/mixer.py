"""Quad-X output mixing (thesis eq. 3.41 generalised to any rotor layout).

Rotor j at ``r_j`` (body FLU) with thrust ``f_j`` gives
``[f_t, m_x, m_y, m_z] = B f`` with ``B`` rows ``[1], [y_j], [−x_j], [s_j c_Q/c_T]``;
the mixer inverts it. Outputs are normalised ``u_j = f_j / (F_nom / 4)``:
collective ``u_f`` (0..1, as PX4's thrust setpoint) maps to ``u_f F_nom``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["QuadMixer"]


class QuadMixer:
    """Normalised motor outputs from collective thrust and body torques."""

    def __init__(self, rotor_pos: Array, spin: Array, drag_to_thrust: float, thrust_nominal_n: float) -> None:
        B = np.vstack([np.ones(4), rotor_pos[:, 1], -rotor_pos[:, 0], spin * drag_to_thrust])
        self.B = B
        self._Binv = np.linalg.inv(B)
        self.thrust_nominal_n = thrust_nominal_n

    def mix(self, thrust_u: float, torque_nm: Array) -> tuple[Array, bool]:
        """Motor outputs in [0, 1] and whether they saturated.

        The collective moves to keep the torques at high thrust (PX4's
        desaturation); at low thrust the torques are scaled down instead
        (airmode off); a torque spread wider than the range is scaled into it.
        """
        t = min(1.0, max(0.0, float(thrust_u)))
        delta = (self._Binv[:, 1:] @ torque_nm) * (4.0 / self.thrust_nominal_n)
        sat = False
        dmax, dmin = float(delta.max()), float(delta.min())
        span = dmax - dmin
        if span > 1.0:
            delta = delta / span
            dmax, dmin = dmax / span, dmin / span
            sat = True
        lo, hi = -dmin, 1.0 - dmax  # lo >= 0: Σ delta = 0
        if t < lo:
            delta = delta * (t / lo) if lo > 0 else delta
            sat = True
        elif t > hi:
            t = hi
            sat = True
        return np.minimum(np.maximum(t + delta, 0.0), 1.0), sat

    def wrench(self, u: Array) -> Array:
        """``[f_t, m_x, m_y, m_z]`` produced by outputs ``u`` at the nominal thrust."""
        return self.B @ (u * self.thrust_nominal_n / 4.0)
