"""Quaternion attitude control (thesis 3.3.3): rate setpoints (3.39) and the
rate PID (3.40). Body frame FLU; quaternions Hamilton, w first."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.model.rotations import quat_conj, quat_mul

Array = NDArray[np.float64]

__all__ = ["rate_setpoint", "RatePID"]


def rate_setpoint(q: ArrayLike, q_d: ArrayLike, tau: ArrayLike, rate_max: ArrayLike) -> Array:
    """``ω^d = (2/τ) sgn(q_err,0) q_err,1:3`` with ``q_err = q⁻¹ ∘ q^d`` (3.39),
    τ per body axis (PX4 MC_*_P = 1/τ), clipped to ``rate_max``."""
    qe = quat_mul(quat_conj(np.asarray(q, float)), np.asarray(q_d, float))
    s = 1.0 if qe[0] >= 0.0 else -1.0  # sgn with sgn(0) = 1: no unwinding (3.29)
    w = 2.0 * s * qe[1:4] / np.asarray(tau, float)
    rm = np.asarray(rate_max, float)
    return np.minimum(np.maximum(w, -rm), rm)


@dataclass
class RatePID:
    """``m^d = K_P ε + K_D ε̇ + K_I ∫ε`` with ``ε = ω^d − ω`` (3.40); the
    integral is clamped to ``±limit`` and frozen while the mixer saturates."""

    kp: Array
    ki: Array
    kd: Array
    limit: Array
    integral: Array = field(default_factory=lambda: np.zeros(3))
    _prev_err: Array | None = None

    def reset(self) -> None:
        self.integral = np.zeros(3)
        self._prev_err = None

    def update(self, rate_sp: Array, rate: Array, dt: float, *, integrate: bool = True) -> Array:
        err = rate_sp - rate
        d_err = np.zeros(3) if self._prev_err is None else (err - self._prev_err) / dt
        self._prev_err = err
        if integrate:
            self.integral = np.minimum(np.maximum(self.integral + self.ki * err * dt, -self.limit), self.limit)
        return self.kp * err + self.kd * d_err + self.integral
