"""First- and second-order kinematics of the FPR (thesis 2.4, eqs 2.15–2.24)
and the actuation wrench (2.28).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from onboard.model.geometry import Frames
from onboard.model.params import RobotParams
from onboard.model.vec import skew_rows

Array = NDArray[np.float64]

_EYE3 = np.eye(3)
_EYE3.flags.writeable = False


def jacobian(params: RobotParams, fr: Frames) -> Array:
    """``J`` with ``v = J ν`` (2.20), shape (3n, 6+n).

    Row block i: ``[1₃, J_ωi, l·y_li at column 6+i]`` with
    ``J_ωi = R_p (r[ᵖr_i]xᵀ + l[ᵖl_i]xᵀ) = -R_p [ᵖr_PBi]x`` (2.19).
    """
    n = params.n
    J = np.zeros((3 * n, 6 + n))
    rows = J.reshape(n, 3, 6 + n)
    rows[:, :, 0:3] = _EYE3
    rows[:, :, 3:6] = -fr.R_p @ skew_rows(fr.r_pb)  # J_ωi, (n,3,3)
    idx = np.arange(n)
    rows[idx, :, 6 + idx] = params.l * fr.y_dir @ fr.R_p.T  # (n,3) l·y_li in F_0
    return J


def jacobian_dot(params: RobotParams, fr: Frames, nu: Array) -> Array:
    """``J̇`` (2.23) at velocity ``ν``, shape (3n, 6+n).

    ``J̇_ωi = -R_p([ω]x[ᵖr_PBi]x + l θ̇_i [ᵖy_i]x)`` and
    ``ẏ_li = R_p(ω × ᵖy_i − θ̇_i ᵖl_i)`` (2.23 with ``ᵖR_li[θ̇δ]x e₁ = θ̇ ᵖy_i``).
    """
    n = params.n
    w = nu[3:6]
    td = nu[6:]
    Jd = np.zeros((3 * n, 6 + n))
    Sw = skew_rows(w)
    inner = Sw[None, :, :] @ skew_rows(fr.r_pb) + (params.l * td)[:, None, None] * skew_rows(fr.y_dir)
    rows = Jd.reshape(n, 3, 6 + n)
    rows[:, :, 3:6] = -fr.R_p[None, :, :] @ inner
    y_dot = np.cross(w[None, :], fr.y_dir) - td[:, None] * fr.l_dir  # in F_p
    idx = np.arange(n)
    rows[idx, :, 6 + idx] = params.l * y_dot @ fr.R_p.T
    return Jd


def forward_kinematics(J: Array, v: Array) -> Array:
    """``ν = J⁺ v`` (2.21): the exact inverse for n = 3, least squares for n > 3."""
    if J.shape[0] == J.shape[1]:
        return np.linalg.solve(J, v)
    return np.linalg.lstsq(J, v, rcond=None)[0]


def forward_kinematics_accel(J: Array, J_dot: Array, nu: Array, v_dot: Array) -> Array:
    """``ν̇ = J⁺ (v̇ − J̇ ν)`` (2.24)."""
    return forward_kinematics(J, v_dot - J_dot @ nu)


def actuation_wrench(J: Array, f: Array) -> Array:
    """``τ = Jᵀ f`` (2.28): thrusts ``f`` (3n, world frame) to generalised forces."""
    return J.T @ f
