"""Generalised coordinates and velocities of the FPR (thesis eqs 2.1–2.3).

``q  = [p_p (3), q_p (4, unit, w first), θ (n)]``  (length 7 + n)
``ν  = [v_p (3, world), ω_p (3, platform frame), θ̇ (n)]``  (length 6 + n)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.model.rotations import QUAT_NORM_TOL, QuaternionError, quat_normalized

Array = NDArray[np.float64]


class StateError(ValueError):
    """A state vector has the wrong size, non-finite values or a bad quaternion."""


def make_q(p: ArrayLike, quat: ArrayLike, theta: ArrayLike) -> Array:
    """Assemble ``q`` from platform position, quaternion and leg angles (2.1)."""
    return np.concatenate([np.asarray(p, float), np.asarray(quat, float), np.asarray(theta, float)])


def make_nu(v: ArrayLike, omega: ArrayLike, theta_dot: ArrayLike) -> Array:
    """Assemble ``ν`` from platform velocity (world), body rate and leg rates (2.2)."""
    return np.concatenate([np.asarray(v, float), np.asarray(omega, float), np.asarray(theta_dot, float)])


def checked_q(q: ArrayLike, n: int, tol: float = QUAT_NORM_TOL) -> Array:
    """Validate ``q`` for ``n`` legs; return a copy with the quaternion normalised.

    Small quaternion drift (``||q_p| - 1| <= tol``) is normalised; larger
    deviations, wrong sizes and non-finite values raise :class:`StateError`.
    """
    qa = np.array(q, dtype=float)
    if qa.shape != (7 + n,):
        raise StateError(f"q must have 7 + n = {7 + n} elements, got shape {qa.shape}")
    if not math.isfinite(float(qa.sum())) and not np.all(np.isfinite(qa)):  # one reduction when finite
        raise StateError(f"q has non-finite values: {qa.tolist()}")
    quat = qa[3:7]
    nrm = math.sqrt(float(quat @ quat))  # as quat_normalized, so the result is the same to the bit
    if abs(nrm - 1.0) > tol:
        try:
            quat_normalized(quat, tol, name="platform quaternion q_p")
        except QuaternionError as exc:
            raise StateError(str(exc)) from None
    qa[3:7] = quat / nrm
    return qa


def checked_vector(x: ArrayLike, size: int, name: str) -> Array:
    """Validate a finite vector of the given size (e.g. ``ν``, ``ν̇``, ``f``)."""
    xa = np.asarray(x, dtype=float)
    if xa.shape != (size,):
        raise StateError(f"{name} must have {size} elements, got shape {xa.shape}")
    if not math.isfinite(float(xa.sum())) and not np.all(np.isfinite(xa)):
        raise StateError(f"{name} has non-finite values: {xa.tolist()}")
    return xa
