"""Slow, straightforward reference of the spatial-vector algorithms (thesis 2.5.3,
eqs 2.46–2.85), written block by block exactly as the equations read.

:mod:`onboard.model.dynamics_spatial` computes the same quantities through
precomputed linear maps (one numpy call per cross-product matrix); the tests
in ``test_spatial_fast.py`` pin it to these formulas on random inputs.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from onboard.model.geometry import Frames
from onboard.model.params import RobotParams


def skew(v: np.ndarray) -> np.ndarray:
    """``[v]x`` (A.50), batched, by element assignment."""
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def spatial_inertia(m, ms, I) -> np.ndarray:
    """(2.47)."""
    X = np.zeros(np.shape(m) + (6, 6))
    S = skew(ms)
    X[..., 0:3, 0:3] = I
    X[..., 0:3, 3:6] = S
    X[..., 3:6, 0:3] = np.swapaxes(S, -1, -2)
    X[..., 3:6, 3:6] = np.asarray(m)[..., None, None] * np.eye(3)
    return X


def cross_motion(v: np.ndarray) -> np.ndarray:
    """``ṽx`` (2.49)."""
    W, V = skew(v[..., 0:3]), skew(v[..., 3:6])
    X = np.zeros(v.shape[:-1] + (6, 6))
    X[..., 0:3, 0:3] = W
    X[..., 3:6, 0:3] = V
    X[..., 3:6, 3:6] = W
    return X


def cross_force(v: np.ndarray) -> np.ndarray:
    """``ṽx* = -(ṽx)ᵀ`` (2.48)."""
    return -np.swapaxes(cross_motion(v), -1, -2)


def cross_force_bar(f: np.ndarray) -> np.ndarray:
    """``f̃x̄*`` (2.69–2.70)."""
    Mt, Ft = -skew(f[..., 0:3]), -skew(f[..., 3:6])
    X = np.zeros(f.shape[:-1] + (6, 6))
    X[..., 0:3, 0:3] = Mt
    X[..., 0:3, 3:6] = Ft
    X[..., 3:6, 0:3] = Ft
    return X


def coriolis_factor(v: np.ndarray, Ihat: np.ndarray) -> np.ndarray:
    """(2.68)."""
    Iv = np.einsum("...ij,...j->...i", Ihat, v)
    return 0.5 * (cross_force(v) @ Ihat + cross_force_bar(Iv) - Ihat @ cross_motion(v))


def inertias(params: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """``Ĩ_p`` (2.51) and ``Ĩ_i`` (2.52)."""
    I_p = spatial_inertia(np.asarray(params.m_p), params.ms_p, params.I_p)
    return I_p, spatial_inertia(params.m, params.ms, params.I)


def leg_motion_transforms(params: RobotParams, fr: Frames) -> np.ndarray:
    """``ⁱX_p = diag(E, E) [[1, 0], [-[ᵖr_PAi]x, 1]]``, ``E = ᵖR_liᵀ`` (2.60)."""
    n = params.n
    shift = np.tile(np.eye(6), (n, 1, 1))
    shift[:, 3:6, 0:3] = -skew(params.r_pa)
    E = np.swapaxes(fr.R_l, -1, -2)
    D = np.zeros((n, 6, 6))
    D[:, 0:3, 0:3] = E
    D[:, 3:6, 3:6] = E
    return D @ shift


def platform_subspace(R_p: np.ndarray, nu_p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``S_p`` (2.61) and ``Ṡ_p = [[0, [ω]x], [0, [R_pᵀ v_p]x]]`` (see dynamics_spatial)."""
    S = np.zeros((6, 6))
    S[0:3, 3:6] = np.eye(3)
    S[3:6, 0:3] = R_p.T
    Sd = np.zeros((6, 6))
    Sd[0:3, 3:6] = skew(nu_p[3:6])
    Sd[3:6, 3:6] = skew(R_p.T @ nu_p[0:3])
    return S, Sd


def inertia_coriolis(
    params: RobotParams,
    fr: Frames,
    nu: np.ndarray,
    subspace: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] = platform_subspace,
) -> tuple[np.ndarray, np.ndarray]:
    """``(M, C)`` (2.53–2.85) as written; ``subspace`` gives ``(S_p, Ṡ_p)``."""
    n = params.n
    td = nu[6:]
    S_p, Sd_p = subspace(fr.R_p, nu[0:6])
    X = leg_motion_transforms(params, fr)
    Xt = np.swapaxes(X, -1, -2)
    I_p, I_l = inertias(params)

    v_p = S_p @ nu[0:6]
    v_l = X @ v_p
    v_l[:, 2] += td  # (2.73)
    Sd_l = cross_motion(v_l)[:, :, 2]  # (2.81)
    B_p = coriolis_factor(v_p, I_p)
    B_l = coriolis_factor(v_l, I_l)

    F1 = np.einsum("kij,kj->ki", I_l, Sd_l) + B_l[:, :, 2]
    F2 = I_l[:, :, 2]
    F3 = B_l[:, 2, :]
    M = np.zeros((6 + n, 6 + n))
    C = np.zeros((6 + n, 6 + n))
    idx = np.arange(n)
    C[6 + idx, 6 + idx] = F1[:, 2]
    M[6 + idx, 6 + idx] = F2[:, 2]
    pF1 = np.einsum("kij,kj->ki", Xt, F1)
    pF2 = np.einsum("kij,kj->ki", Xt, F2)
    pF3 = np.einsum("kij,kj->ki", Xt, F3)
    C[0:6, 6:] = S_p.T @ pF1.T  # (2.84)
    C[6:, 0:6] = (Sd_p.T @ pF2.T + S_p.T @ pF3.T).T
    M[0:6, 6:] = S_p.T @ pF2.T  # (2.63)
    M[6:, 0:6] = M[0:6, 6:].T
    Ic = I_p + (Xt @ I_l @ X).sum(axis=0)  # (2.59)
    Bc = B_p + (Xt @ B_l @ X).sum(axis=0)  # (2.80)
    C[0:6, 0:6] = S_p.T @ (Ic @ Sd_p + Bc @ S_p)
    M[0:6, 0:6] = S_p.T @ Ic @ S_p
    return M, C
