"""Inverse dynamics by the recursive Newton–Euler algorithm (Khalil's method,
thesis 2.5.2, eqs 2.31–2.45), vectorised over legs and over a batch of
accelerations so that the whole inertia matrix is one call.

The platform is the floating base; each leg carries its multirotor as a
point mass at the tip (composite parameters of eqs 2.36–2.42).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from onboard.model.geometry import Frames
from onboard.model.params import RobotParams

Array = NDArray[np.float64]


def rne(params: RobotParams, fr: Frames, nu: Array, nu_dot: Array, gravity: float) -> Array:
    """Actuation wrench ``τ`` for ``(q, ν, ν̇)`` (2.25, 2.45).

    ``nu_dot`` may be (N,) or a batch (B, N); the result has the same shape.
    ``gravity`` is g in m/s² (0 removes the gravity terms), folded into the
    platform acceleration as in (2.39).
    """
    batch = nu_dot.ndim == 2
    nd = nu_dot if batch else nu_dot[None, :]
    R_p, R_l = fr.R_p, fr.R_l
    w = nu[3:6]
    td = nu[6:]
    a_p = nd[:, 0:3] + np.array([0.0, 0.0, gravity])  # a_p − 𝔤 (2.39)
    pa = a_p @ R_p  # ᵖa_p = R_pᵀ(a_p − 𝔤), (B,3)
    wd = nd[:, 3:6]  # ᵖω̇_p
    tdd = nd[:, 6:]  # θ̈

    # Platform's own Newton–Euler terms (2.31) in F_p.
    ms_p, I_p = params.ms_p, params.I_p
    f_p = params.m_p * pa + np.cross(wd, ms_p) + np.cross(w, np.cross(w, ms_p))[None, :]
    m_p = wd @ I_p.T + np.cross(ms_p[None, :], pa) + np.cross(w, I_p @ w)[None, :]

    # Forward recursion to the legs (2.33–2.34), in each F_li.
    r_pa = fr.r_pa  # (n,3)
    w_lp = np.einsum("kji,j->ki", R_l, w)  # ˡⁱω_p = ᵖR_liᵀ ᵖω_p, (n,3)
    w_l = w_lp.copy()
    w_l[:, 2] += td  # + θ̇ δ
    acc_at_a = (
        pa[:, None, :]
        + np.cross(wd[:, None, :], r_pa[None, :, :])
        + np.cross(w, np.cross(w, r_pa))[None, :, :]
    )  # ᵖa at A_i, (B,n,3)
    a_l = np.einsum("kji,bkj->bki", R_l, acc_at_a)  # (B,n,3)
    wd_l = np.einsum("kji,bj->bki", R_l, wd)
    wd_l[:, :, 2] += tdd
    wd_l += (td[:, None] * np.cross(w_lp, np.array([0.0, 0.0, 1.0])))[None, :, :]

    # Leg Newton–Euler (2.40) with composite parameters.
    m, ms, I = params.m, params.ms, params.I
    f_l = (
        m[None, :, None] * a_l
        + np.cross(wd_l, ms[None, :, :])
        + np.cross(w_l, np.cross(w_l, ms))[None, :, :]
    )
    Iw = np.einsum("kij,kj->ki", I, w_l)
    m_l = np.einsum("kij,bkj->bki", I, wd_l) + np.cross(ms[None, :, :], a_l) + np.cross(w_l, Iw)[None, :, :]

    # Backward recursion (2.43–2.45).
    f_lp = np.einsum("kij,bkj->bki", R_l, f_l)  # ᵖf_p,i
    m_lp = np.einsum("kij,bkj->bki", R_l, m_l)
    f_p = f_p + f_lp.sum(axis=1)
    m_p = m_p + (m_lp + np.cross(r_pa[None, :, :], f_lp)).sum(axis=1)

    tau = np.empty_like(nd)
    tau[:, 0:3] = f_p @ R_p.T
    tau[:, 3:6] = m_p
    tau[:, 6:] = m_l[:, :, 2]  # δ_iᵀ ˡⁱm_p,i
    return tau if batch else tau[0]


def inertia_rne(params: RobotParams, fr: Frames) -> Array:
    """``M(q)``: column r is RNE with ``ν = 0``, ``ν̇ = e_r``, ``g = 0`` (thesis 2.5.2)."""
    N = params.dof
    return rne(params, fr, np.zeros(N), np.eye(N), 0.0).T


def bias_rne(params: RobotParams, fr: Frames, nu: Array, gravity: float | None = None) -> Array:
    """``c(q, ν) = C ν + g``: RNE with ``ν̇ = 0`` (``gravity=0`` gives ``C ν`` only)."""
    g = params.g if gravity is None else gravity
    return rne(params, fr, nu, np.zeros(params.dof), g)
