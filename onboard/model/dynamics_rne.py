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
from onboard.model.vec import cross, matvec, tmatvec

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
    f_p = params.m_p * pa + cross(wd, ms_p) + cross(w, cross(w, ms_p))
    m_p = wd @ I_p.T + cross(ms_p, pa) + cross(w, I_p @ w)

    # Forward recursion to the legs (2.33–2.34), in each F_li.
    r_pa = fr.r_pa  # (n,3)
    w_lp = w @ R_l  # ˡⁱω_p = ᵖR_liᵀ ᵖω_p, (n,3)
    w_l = w_lp.copy()
    w_l[:, 2] += td  # + θ̇ δ
    acc_at_a = pa[:, None, :] + cross(wd[:, None, :], r_pa) + cross(w, cross(w, r_pa))  # ᵖa at A_i, (B,n,3)
    a_l = tmatvec(R_l, acc_at_a)  # (B,n,3)
    wd_l = tmatvec(R_l, wd[:, None, :])
    wd_l[:, :, 2] += tdd
    wd_l[:, :, 0] += td * w_lp[:, 1]  # + θ̇ (ˡⁱω_p × δ) = θ̇ [ω_y, -ω_x, 0]
    wd_l[:, :, 1] -= td * w_lp[:, 0]

    # Leg Newton–Euler (2.40) with composite parameters.
    m, ms, I = params.m, params.ms, params.I
    f_l = m[:, None] * a_l + cross(wd_l, ms) + cross(w_l, cross(w_l, ms))
    m_l = matvec(I, wd_l) + cross(ms, a_l) + cross(w_l, matvec(I, w_l))

    # Backward recursion (2.43–2.45).
    f_lp = matvec(R_l, f_l)  # ᵖf_p,i
    m_lp = matvec(R_l, m_l)
    f_p = f_p + f_lp.sum(axis=1)
    m_p = m_p + (m_lp + cross(r_pa, f_lp)).sum(axis=1)

    tau = np.empty_like(nd)
    tau[:, 0:3] = f_p @ R_p.T
    tau[:, 3:6] = m_p
    tau[:, 6:] = m_l[:, :, 2]  # δ_iᵀ ˡⁱm_p,i
    return tau if batch else tau[0]


def _bias(params: RobotParams, fr: Frames, nu: Array, gravity: float) -> Array:
    """:func:`rne` with ``ν̇ = 0``, the zero terms skipped (the control-loop path)."""
    R_p, R_l = fr.R_p, fr.R_l
    w = nu[3:6]
    td = nu[6:]
    pa = gravity * R_p[2]  # R_pᵀ [0, 0, g]
    ms_p, I_p = params.ms_p, params.I_p
    f_p = params.m_p * pa + cross(w, cross(w, ms_p))
    m_p = cross(ms_p, pa) + cross(w, I_p @ w)
    r_pa = fr.r_pa
    w_lp = w @ R_l
    w_l = w_lp.copy()
    w_l[:, 2] += td
    a_l = tmatvec(R_l, pa + cross(w, cross(w, r_pa)))
    wd_l = np.zeros_like(w_lp)
    wd_l[:, 0] = td * w_lp[:, 1]
    wd_l[:, 1] = -td * w_lp[:, 0]
    m, ms, I = params.m, params.ms, params.I
    f_l = m[:, None] * a_l + cross(wd_l, ms) + cross(w_l, cross(w_l, ms))
    m_l = matvec(I, wd_l) + cross(ms, a_l) + cross(w_l, matvec(I, w_l))
    f_lp = matvec(R_l, f_l)
    m_lp = matvec(R_l, m_l)
    tau = np.empty(6 + params.n)
    tau[0:3] = R_p @ (f_p + f_lp.sum(axis=0))
    tau[3:6] = m_p + (m_lp + cross(r_pa, f_lp)).sum(axis=0)
    tau[6:] = m_l[:, 2]
    return tau


def inertia_rne(params: RobotParams, fr: Frames) -> Array:
    """``M(q)``: column r is RNE with ``ν = 0``, ``ν̇ = e_r``, ``g = 0`` (thesis 2.5.2)."""
    N = params.dof
    return rne(params, fr, np.zeros(N), np.eye(N), 0.0).T


def bias_rne(params: RobotParams, fr: Frames, nu: Array, gravity: float | None = None) -> Array:
    """``c(q, ν) = C ν + g``: RNE with ``ν̇ = 0`` (``gravity=0`` gives ``C ν`` only)."""
    return _bias(params, fr, nu, params.g if gravity is None else gravity)
