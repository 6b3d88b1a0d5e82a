"""Small batched 3-vector helpers, faster than their numpy generics on tiny arrays."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def cross(a: Array, b: Array) -> Array:
    """Row-wise ``a × b`` over broadcast leading axes (np.cross is ~3x slower here)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    c0 = a1 * b2 - a2 * b1
    out = np.empty(c0.shape + (3,))
    out[..., 0] = c0
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def skew_rows(v: Array) -> Array:
    """Batched skew matrices ``[v_i]x`` (A.50) for ``v`` of shape (..., 3)."""
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def matvec(A: Array, x: Array) -> Array:
    """Batched ``A @ x`` for A (..., 3, 3) and x (..., 3)."""
    return (A @ x[..., None])[..., 0]


def tmatvec(A: Array, x: Array) -> Array:
    """Batched ``Aᵀ @ x`` for A (..., 3, 3) and x (..., 3)."""
    return (x[..., None, :] @ A)[..., 0, :]
