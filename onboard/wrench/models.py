"""Thrust-to-wrench maps of the FPR at one configuration (the 'wrench problem').

Every model yields, per multirotor i, the map ``A_i`` (6×3) from its thrust
``f_i`` (world frame) to the platform wrench ``[f_p (F_0), m_p (F_p)]``, the
limb-equilibrium row ``u_i`` and its target ``c_i`` (``u_iᵀ f_i = c_i``) and
the point ``p`` of R⁶ the thrusts must reach to hold the robot still. The
margins are distances from ``p`` to the boundary of ``S = ⊕ A_i P_i``.

``default`` — the foundation model (thesis 2.5.1, 2.5.4, 5.2): ``W = Jᵀ``
    (``τ = Jᵀ f``, eq. 2.28), static equilibrium ``Jᵀ f = g(q)``. Leg rows give
    ``u_i = l y_i`` (in F_0), ``c_i = g_{6+i}``; ``p = g(q)[0:6]``.

``paper`` — paper eqs (23)–(36) with ``W_p`` (S_τ of eq. 27 removes the moment
    about each revolute axis) and limb equilibrium ``τ_li = −τ_g,li`` (eq. 40;
    eq. 42 prints ``d_w = +τ_g,l``, a sign slip). ``p = −c_g,p`` (eq. 45). The
    constant limb gravity moment is the *consistent* one: S_τ applied to it as
    to the thrusts (section 2.2: the axis component is balanced by the limb,
    not transmitted). This reproduces ``default`` exactly (pinned by tests).

``paper-literal`` — as ``paper`` but with eq. (26) as printed: the full moment
    of the limbs' weight about P, axis component included, is added to the
    platform. The point then moves by ``Σ_i k_i τ_g,li`` (F_p) in moment,
    i.e. each limb's weight moment about its own revolute axis is counted
    twice (once balanced by the thrust, once again on the platform).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.model import geometry, kinematics, statics
from onboard.model.kinematics import skew_rows
from onboard.model.params import RobotParams

Array = NDArray[np.float64]

MODELS = ("default", "paper", "paper-literal")


@dataclass(frozen=True)
class WrenchProblem:
    """Maps and equilibrium targets at one configuration."""

    A: Array  #: (n, 6, 3) thrust → platform wrench [force F_0; moment F_p]
    u: Array  #: (n, 3) limb-equilibrium rows (joint moment per unit thrust) [m]
    c: Array  #: (n,) required joint moments [N m]
    p: Array  #: (6,) wrench the thrusts must produce to hold the robot [N, N m]
    r_p: float  #: platform radius for the moment scaling of ζ [m]


def default_problem(params: RobotParams, q: Array) -> WrenchProblem:
    """``W = Jᵀ`` and ``g(q)`` of the foundation model (eqs 2.20, 2.28, 2.86–2.91)."""
    fr = geometry.frames(params, q)
    J = kinematics.jacobian(params, fr)
    g = statics.gravity_static(params, fr)
    n = params.n
    Jb = J.reshape(n, 3, 6 + n)
    A = np.transpose(Jb[:, :, 0:6], (0, 2, 1))  # (n, 6, 3) = J_iᵀ platform part
    idx = np.arange(n)
    u = Jb[idx, :, 6 + idx]  # (n, 3) = l·y_i in F_0
    return WrenchProblem(A=np.ascontiguousarray(A), u=u, c=g[6:].copy(), p=g[0:6].copy(), r_p=params.r)


def paper_problem(params: RobotParams, q: Array, literal: bool = False) -> WrenchProblem:
    """Paper eqs (23)–(45), consistent (default) or with eq. (26) as printed."""
    fr = geometry.frames(params, q)
    n = params.n
    Rp = fr.R_p
    grav = np.array([0.0, 0.0, -params.g])
    g_p = Rp.T @ grav  # ᴾg
    k = fr.R_l[:, :, 2]  # (n,3) revolute axes in F_p
    r_ab = params.l * fr.l_dir  # ᴾr_AiBi
    r_ag = np.einsum("kij,j->ki", fr.R_l, params.ms_l) / params.m_l  # ᴾr_AiGi
    S_ab = skew_rows(r_ab)  # (n,3,3)
    proj = np.eye(3)[None] - k[:, :, None] * k[:, None, :]  # ᴾR_li S_τ ᴾR_liᵀ
    W_tau = proj @ S_ab @ Rp.T + skew_rows(fr.r_pa) @ Rp.T  # (31)
    A = np.zeros((n, 6, 3))
    A[:, 0:3, :] = np.eye(3)
    A[:, 3:6, :] = W_tau
    u = np.einsum("ki,kij->kj", k, S_ab @ Rp.T)  # (36): k_iᵀ[r_AB]x R_pᵀ (= l y_i in F_0)
    m_d = params.m_b
    leg_grav = m_d[:, None] * np.cross(r_ab, g_p) + params.m_l * np.cross(r_ag, g_p)  # about A_i
    tau_g_l = np.einsum("ki,ki->k", k, leg_grav)  # τ_g,li (40)
    if literal:
        transmitted = leg_grav  # eq. (26) as printed
    else:
        transmitted = np.einsum("kij,kj->ki", proj, leg_grav)  # S_τ applied (sec. 2.2, eq. 24)
    c_m = (transmitted + (m_d + params.m_l)[:, None] * np.cross(fr.r_pa, g_p)).sum(axis=0)
    c_m = c_m + np.cross(params.ms_p, g_p)  # τ_g,p (5), zero when the CoM is at P
    c_f = (params.m_p + (m_d + params.m_l).sum()) * grav  # (25), (45)
    p = -np.concatenate([c_f, c_m])  # w_p = −c_g,p
    return WrenchProblem(A=A, u=u, c=-tau_g_l, p=p, r_p=params.r)


def wrench_problem(params: RobotParams, q: Array, model: str = "default") -> WrenchProblem:
    """Dispatch on the model name (see module docstring).

    Low level and unchecked (like ``onboard.model.geometry.frames``): pass
    ``q`` through :func:`onboard.wrench.checked_q` first — a non-unit
    quaternion would give a non-orthogonal ``R_p``.
    """
    if model == "default":
        return default_problem(params, q)
    if model == "paper":
        return paper_problem(params, q, literal=False)
    if model == "paper-literal":
        return paper_problem(params, q, literal=True)
    from onboard.wrench.errors import WrenchInputError

    raise WrenchInputError(f"wrench model {model!r}: choose one of {', '.join(MODELS)}")
