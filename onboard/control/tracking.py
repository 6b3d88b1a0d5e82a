"""Tracking errors: quaternion orientation error (3.28–3.29) and the
configuration error of the decentralized controllers (3.27, 4.29).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["orientation_error", "orientation_error_f", "tracking_error"]


def orientation_error(quat: Array, quat_d: Array) -> Array:
    """``ε_o = sgn(𝔮⁰_err) 𝔮_err,1:3`` with ``𝔮_err = 𝔮⁻¹ ∘ 𝔮ᵈ`` (3.28), sgn of (3.29).

    Expressed in the body frame of ``quat``; ``ε_o(𝔮) = ε_o(−𝔮)`` (no unwinding).
    """
    q, q_d = np.asarray(quat, dtype=float).tolist(), np.asarray(quat_d, dtype=float).tolist()
    return np.array(orientation_error_f(q, q_d))


def orientation_error_f(quat: list[float], quat_d: list[float]) -> tuple[float, float, float]:
    """:func:`orientation_error` on plain floats."""
    a0, a1, a2, a3 = quat[0], -quat[1], -quat[2], -quat[3]  # 𝔮⁻¹ (A.47), unit quaternion
    b0, b1, b2, b3 = quat_d
    e0 = a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3  # (A.48)
    e = (
        a0 * b1 + b0 * a1 + a2 * b3 - a3 * b2,
        a0 * b2 + b0 * a2 + a3 * b1 - a1 * b3,
        a0 * b3 + b0 * a3 + a1 * b2 - a2 * b1,
    )
    return e if e0 >= 0.0 else (-e[0], -e[1], -e[2])  # (3.29): sgn(0) = 1


def tracking_error(q: Array, q_d: Array, *, decentralized: bool = True) -> Array:
    """Configuration error ``ε(qᵈ, q)`` (3.27); (4.29) when ``decentralized``.

    Decentralized (4.29): the platform position is unknown, so its error is
    zero; the yaw (body-z) component of ε_o is zeroed too, since the
    platform yaw is unknown as well (the flat frame has zero yaw by
    definition, 4.3.1).
    """
    qa, qb = q.tolist(), q_d.tolist()  # plain floats: one array built at the end
    e = orientation_error_f(qa[3:7], qb[3:7])
    legs = (q_d[7:] - q[7:]).tolist()
    if decentralized:
        return np.array([0.0, 0.0, 0.0, e[0], e[1], 0.0, *legs])
    return np.array([qb[0] - qa[0], qb[1] - qa[1], qb[2] - qa[2], *e, *legs])
