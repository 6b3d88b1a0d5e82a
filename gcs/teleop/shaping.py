"""Operator input shaping: dead zone, expo, rate limit, low-pass with derivative.

Pure functions and small stateful filters (numpy in, numpy out, time step
as an argument). Thesis sec. 4.3.1: the operator's commands χ^d (4.25) are
low-pass filtered and the filter also outputs χ̇^d, both sent to the
controllers, which build ν^d and ν̇^d from them (4.26).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["dead_zone", "expo", "RateLimiter", "LowPassDerivative"]

F = NDArray[np.float64]


def dead_zone(x: ArrayLike, width: ArrayLike) -> F:
    """Rescaled dead zone: 0 for |x| <= width, then linear to ±1 at |x| = 1.

    Continuous at the edge (no jump, the fine-positioning problem of thesis
    4.4.1 comes from a *large* hardware dead zone; keep ``width`` small).
    """
    x = np.clip(np.asarray(x, dtype=float), -1.0, 1.0)
    w = np.asarray(width, dtype=float)
    mag = np.maximum(np.abs(x) - w, 0.0) / np.maximum(1.0 - w, 1e-12)
    return np.sign(x) * mag


def expo(x: ArrayLike, e: ArrayLike) -> F:
    """RC-style expo ``(1-e) x + e x³`` (e in [0, 1]): finer control near centre."""
    x = np.asarray(x, dtype=float)
    e = np.asarray(e, dtype=float)
    return (1.0 - e) * x + e * x**3


class RateLimiter:
    """Limit how fast a signal may change: |Δy| <= max_rate · dt per step."""

    def __init__(self, max_rate: ArrayLike, initial: ArrayLike) -> None:
        self.max_rate = np.asarray(max_rate, dtype=float)
        self.y = np.array(initial, dtype=float)

    def reset(self, value: ArrayLike) -> None:
        self.y = np.array(value, dtype=float)

    def step(self, target: ArrayLike, dt: float) -> F:
        step = self.max_rate * dt
        self.y = self.y + np.clip(np.asarray(target, dtype=float) - self.y, -step, step)
        return self.y.copy()


class LowPassDerivative:
    """Second-order low-pass filter whose state gives the signal and its derivative.

    Per axis ``ÿ = ω²(u − y) − 2ζω ẏ`` (ω = 2π·cutoff_hz, ζ = damping; ζ = 1 is
    critically damped: a step is followed without overshoot). The outputs are
    χ^d = y and χ̇^d = ẏ of thesis sec. 4.3.1, so ẏ is the exact derivative of
    y, continuous even for a step input (ÿ stays bounded). Discretized exactly
    (zero-order hold on u), stable for any dt.
    """

    def __init__(self, cutoff_hz: ArrayLike, damping: ArrayLike = 1.0, initial: ArrayLike = 0.0) -> None:
        w = 2.0 * np.pi * np.atleast_1d(np.asarray(cutoff_hz, dtype=float))
        z = np.broadcast_to(np.asarray(damping, dtype=float), w.shape).copy()
        if np.any(w <= 0) or np.any(z <= 0) or not (np.all(np.isfinite(w)) and np.all(np.isfinite(z))):
            raise ValueError(f"cutoff_hz and damping must be finite and > 0, got {cutoff_hz!r}, {damping!r}")
        self.omega, self.zeta = w, z
        self.y = np.broadcast_to(np.asarray(initial, dtype=float), w.shape).copy()
        self.yd = np.zeros_like(self.y)
        self._dt = -1.0
        self._Ad = np.empty((w.size, 2, 2))
        self._Bd = np.empty((w.size, 2))

    def reset(self, value: ArrayLike, rate: ArrayLike = 0.0) -> None:
        self.y = np.broadcast_to(np.asarray(value, dtype=float), self.omega.shape).copy()
        self.yd = np.broadcast_to(np.asarray(rate, dtype=float), self.omega.shape).copy()

    def _discretize(self, dt: float) -> None:
        from scipy.linalg import expm

        for k, (w, z) in enumerate(zip(self.omega, self.zeta)):
            M = np.zeros((3, 3))
            M[0, 1] = 1.0
            M[1, 0], M[1, 1], M[1, 2] = -(w**2), -2.0 * z * w, w**2
            E = expm(M * dt)  # augmented ZOH: [[Ad, Bd], [0, 1]]
            self._Ad[k], self._Bd[k] = E[:2, :2], E[:2, 2]
        self._dt = dt

    def step(self, u: ArrayLike, dt: float) -> tuple[F, F]:
        """Advance by ``dt`` with input ``u``; returns (y, ẏ) = (χ^d, χ̇^d)."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        if abs(dt - self._dt) > 1e-12:
            self._discretize(dt)
        u = np.broadcast_to(np.asarray(u, dtype=float), self.y.shape)
        s = np.stack([self.y, self.yd], axis=-1)  # (k, 2)
        s = np.einsum("kij,kj->ki", self._Ad, s) + self._Bd * u[:, None]
        self.y, self.yd = s[:, 0].copy(), s[:, 1].copy()
        return self.y.copy(), self.yd.copy()
