"""Small batched 3-vector helpers, faster than their numpy generics on tiny arrays.

Cross-product matrices are built by one product with a constant ±1/0 map
(:func:`skew_map`): ``(v @ K).reshape(shape)`` places every ``±v_k`` where it
belongs in one numpy call instead of a dozen slice assignments. For finite
``v`` the result is exactly that of the slice assignments (each entry is
``±1·v_k`` plus exact zeros); a non-finite entry of ``v`` spreads NaN over
the whole matrix (``inf · 0``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: ``[a]x = [[0, -a₂, a₁], [a₂, 0, -a₀], [-a₁, a₀, 0]]`` (A.50) as (row, col, k, sign).
_SKEW_ENTRIES = ((0, 1, 2, -1.0), (0, 2, 1, 1.0), (1, 0, 2, 1.0), (1, 2, 0, -1.0), (2, 0, 1, -1.0), (2, 1, 0, 1.0))


def skew_map(shape: tuple[int, int], size: int, blocks: Sequence[tuple[int, int, int, float]]) -> Array:
    """Constant ``K`` (size, rows·cols) with ``(v @ K).reshape(shape)`` the matrix whose
    3x3 block at ``(row, col)`` is ``sign · [v[start:start+3]]x`` for each
    ``(row, col, start, sign)`` in ``blocks``, zero elsewhere."""
    rows, cols = shape
    K = np.zeros((size, rows * cols))
    for r0, c0, s0, sign in blocks:
        for r, c, k, sg in _SKEW_ENTRIES:
            K[s0 + k, (r0 + r) * cols + c0 + c] = sign * sg
    K.flags.writeable = False  # a constant
    return K


_SKEW = skew_map((3, 3), 3, [(0, 0, 0, 1.0)])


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
    return (v @ _SKEW).reshape(v.shape[:-1] + (3, 3))


def matvec(A: Array, x: Array) -> Array:
    """Batched ``A @ x`` for A (..., 3, 3) and x (..., 3)."""
    return (A @ x[..., None])[..., 0]


def tmatvec(A: Array, x: Array) -> Array:
    """Batched ``Aᵀ @ x`` for A (..., 3, 3) and x (..., 3)."""
    return (x[..., None, :] @ A)[..., 0, :]
