"""Geometry of the FPR: leg frames, inverse geometric model, leg angles
(thesis 2.3, eqs 2.4–2.12, and 4.17–4.18). Pure numpy, any n >= 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.model.params import RobotParams
from onboard.model.rotations import quat_to_rot

Array = NDArray[np.float64]


def leg_rotations(alpha: Array, theta: Array) -> Array:
    """``ᵖR_li = Rz(α_i) Rx(-π/2) Rz(θ_i)`` for all legs, shape (n, 3, 3) (2.8)."""
    ca, sa = np.cos(alpha).tolist(), np.sin(alpha).tolist()
    ct, st = np.cos(theta).tolist(), np.sin(theta).tolist()
    return np.array(  # scalar products: cheaper than nine slice assignments for small n
        [((c * t, -c * u, -s), (s * t, -s * u, c), (-u, -t, 0.0)) for c, s, t, u in zip(ca, sa, ct, st)]
    ).reshape(-1, 3, 3)


def joint_positions(params: RobotParams) -> Array:
    """``ᵖr_PAi = r · [cos α_i, sin α_i, 0]``, shape (n, 3) (2.7, 2.12)."""
    return params.r_pa


@dataclass(frozen=True)
class Frames:
    """Everything geometric at one configuration, computed once and shared.

    All ``(n, 3)`` vectors are expressed in the platform frame F_p.
    """

    R_p: Array  #: (3,3) platform orientation (A.60)
    R_l: Array  #: (n,3,3) ᵖR_li (2.8)
    r_pa: Array  #: (n,3) ᵖr_PAi
    l_dir: Array  #: (n,3) ᵖl_i, unit leg direction = first column of ᵖR_li
    y_dir: Array  #: (n,3) second column of ᵖR_li (motion direction of θ̇_i)
    r_pb: Array  #: (n,3) ᵖr_PBi = ᵖr_PAi + l ᵖl_i


def frames(params: RobotParams, q: Array, R_p: Array | None = None) -> Frames:
    """Leg frames and lever arms at ``q`` (unchecked; see ``state.checked_q``).

    ``R_p``: the platform rotation ``R(q₃:₇)`` (A.60) if the caller has it already.
    """
    R_l = leg_rotations(params.alpha, q[7:])
    r_pa = params.r_pa
    l_dir = R_l[:, :, 0]
    return Frames(
        R_p=quat_to_rot(q[3:7]) if R_p is None else R_p,
        R_l=R_l,
        r_pa=r_pa,
        l_dir=l_dir,
        y_dir=R_l[:, :, 1],
        r_pb=r_pa + params.l * l_dir,
    )


def igm(params: RobotParams, q: Array, fr: Frames | None = None) -> Array:
    """Multirotor positions ``p_i = p_p + R_p(r ᵖr_i + l ᵖl_i)``, shape (n, 3) (2.5, 2.9)."""
    fr = fr or frames(params, q)
    return q[0:3][None, :] + fr.r_pb @ fr.R_p.T


def _angle_between(u: Array, v: Array) -> Array:
    """Row-wise angle in [0, π] between vectors (robust form of acos of the cosine)."""
    cross = np.linalg.norm(np.cross(u, v), axis=-1)
    dot = np.einsum("ij,ij->i", u, v)
    return np.arctan2(cross, dot)


def leg_angles_world(params: RobotParams, p_p: ArrayLike, quat: ArrayLike, p_quads: ArrayLike) -> Array:
    """Leg angles from multirotor positions in the world frame (2.10–2.12)."""
    R = quat_to_rot(np.asarray(quat, float))
    pa = joint_positions(params) @ R.T  # PA_i in F_0
    ab = np.asarray(p_quads, float) - (np.asarray(p_p, float)[None, :] + pa)  # A_iB_i (2.12)
    return _angle_between(pa, ab)  # (2.11), via atan2 for accuracy near 0 and π


def leg_angles_local(params: RobotParams, p_quads_in_platform: ArrayLike) -> Array:
    """Leg angles from multirotor positions ᵖp_i in the platform frame (4.17–4.18)."""
    pa = joint_positions(params)
    ab = np.asarray(p_quads_in_platform, float) - pa  # (4.17)
    return _angle_between(ab, pa)  # (4.18)
