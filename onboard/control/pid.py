"""PID computed-torque motion law (thesis 4.3.2, eqs 4.27–4.29, Table 4.1).

``u = ν̇ᵈ + K_d(νᵈ − ν) + K_p ε + K_i ∫ε dt`` (4.28), then
``f = [Jᵀ]† (M u + c)`` (4.27) — see :mod:`onboard.control.allocation`.

Anti-windup (the thesis saturates the integral term, 4.4.1): each component
of ``∫ε dt`` is clamped to ``±integral_limit`` of its group, and with
``freeze_integral_on_saturation`` the integral is not advanced on a step that
follows a saturated thrust (conditional integration). Saturation is judged
on every agent's thrust (each agent computes them all), so all agents
freeze together and stay consistent.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from onboard.control.config import PidGains, expand

Array = NDArray[np.float64]

__all__ = ["PidLaw"]


class PidLaw:
    """Auxiliary input (4.28) with a saturated integral state."""

    def __init__(self, gains: PidGains, n: int) -> None:
        g = gains
        axes = (g.position_xy, g.position_z, g.orientation_xy, g.orientation_z, g.legs)
        self.kp = expand(*(a.kp for a in axes), n=n)
        self.kd = expand(*(a.kd for a in axes), n=n)
        self.ki = expand(*(a.ki for a in axes), n=n)
        self.limit = expand(*(a.integral_limit for a in axes), n=n)
        self._neg_limit = -self.limit
        self.freeze_on_saturation = g.freeze_integral_on_saturation
        self.integral = np.zeros(6 + n)

    def reset(self) -> None:
        """Zero the integral state."""
        self.integral[:] = 0.0

    def accel(self, eps: Array, nu: Array, nu_d: Array, nu_d_dot: Array, dt: float, freeze: bool) -> Array:
        """Advance ``∫ε`` by ``dt`` (unless ``freeze``), clamp it, return ``u`` (4.28)."""
        if dt > 0.0 and not (freeze and self.freeze_on_saturation):
            # np.clip(∫ + ε dt, -limit, limit) by its two ufuncs (np.clip's Python wrapper costs more)
            x = self.integral + eps * dt
            np.maximum(x, self._neg_limit, out=x)
            np.minimum(x, self.limit, out=self.integral)
        return nu_d_dot + self.kd * (nu_d - nu) + self.kp * eps + self.ki * self.integral
