"""Thrust distribution ``f = [Jᵀ]† τ`` (3.32, 4.27, 4.33) and the robot
velocity from the multirotor velocities ``ν = J⁺ v`` (2.21), both robust to
singular configurations.

For n = 3, J is square (9 x 9) and ``f = J⁻ᵀ τ`` exactly. For n > 3, ``Jᵀ``
is (6+n) x 3n with more columns than rows and (3.32) has infinitely many
solutions; the Moore–Penrose pseudo-inverse picks the minimum-norm one,
``f = J (JᵀJ)⁻¹ τ`` — the smallest total squared thrust that produces τ,
which is also the one every agent computes identically from the same J, τ.
Near a singular configuration (legs at 0 or 90°) ``JᵀJ`` is ill-conditioned;
the solve then falls back to an SVD least-squares solution (finite, never
NaN), and the returned flag says so.

The square solves call LAPACK's ``dgesv`` (LU with partial pivoting, the
routine ``np.linalg.solve`` wraps) directly through SciPy: same algorithm,
without numpy's per-call checks and error-state setup (~4 µs of a 5 µs
solve on these 9x9 systems).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from onboard.model import FPRModel, make_nu

Array = NDArray[np.float64]

__all__ = ["distribute", "forward_kinematics", "hover_thrusts"]

#: Condition number beyond which the configuration is treated as singular.
COND_MAX = 1e8


def _solve(A: Array, b: Array) -> Array | None:
    """``A⁻¹ b`` for square A by LU (``dgesv``); None if A is exactly singular."""
    x, info = lapack.dgesv(A, b)[2:]
    return x if info == 0 else None


def distribute(J: Array, tau: Array) -> tuple[Array, bool]:
    """``f = [Jᵀ]† τ`` (3.32); returns ``(f, singular)``."""
    m, k = J.shape
    if m == k:
        f = _solve(J.T, tau)
    else:
        y = _solve(J.T @ J, tau)
        f = None if y is None else J @ y
    # finite iff every entry is (an inf/NaN entry makes f·f inf/NaN; NaN compares False)
    if f is not None and float(f @ f) < 1e12:
        return f, False
    f = np.linalg.lstsq(J.T, tau, rcond=1.0 / COND_MAX)[0]
    return f, True


def forward_kinematics(J: Array, v: Array) -> tuple[Array, bool]:
    """``ν = J⁺ v`` (2.21): exact for n = 3, least squares for n > 3; ``(ν, singular)``."""
    m, k = J.shape
    nu = _solve(J, v) if m == k else _solve(J.T @ J, J.T @ v)
    if nu is not None and float(nu @ nu) < 1e12:
        return nu, False
    return np.linalg.lstsq(J, v, rcond=1.0 / COND_MAX)[0], True


def hover_thrusts(model: FPRModel, q: Array) -> Array:
    """The static thrusts that hold the robot still at ``q``: ``f = [Jᵀ]† g(q)``
    (2.28 with ν = 0, 2.86, 3.32), one row per quadrotor, (n, 3) in F_0 [N]."""
    terms = model.evaluate(q, make_nu(np.zeros(3), np.zeros(3), np.zeros(model.n)))
    return distribute(terms.J, terms.g)[0].reshape(model.n, 3)
