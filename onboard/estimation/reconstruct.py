"""Robot state reconstruction from onboard estimates (thesis 4.2.3, 4.3.1).

On agent *i*, from the filtered ``ᵖT_bᵢ`` (EKF), its own IMU attitude and
body velocity:

* leg angle ``θᵢ`` (4.17–4.18);
* platform roll/pitch in the flat frame ``F_Fp`` (4.19–4.21) and ``ᶠᵖR_p``;
* ``ᶠᵖT_bᵢ = ᶠᵖT_p ᵖT_bᵢ`` (4.22) and ``ᶠᵖvᵢ = ᶠᵖRᵢ ᵇⁱvᵢ`` (4.23);
* the information vector ``ζᵢ = [θᵢ, ᶠᵖvᵢ, ᶠᵖqᵢ, f_t,iᵈ]`` (4.31, 4.36), as
  the one ζ type of the project, :class:`onboard.messages.AgentInfo`.

The robot state built from the own estimate and the peers' ``ζⱼ``,
``q = [0₃, ᶠᵖq_p, θ]`` (4.24) and ``ν = J⁺ ᶠᵖv`` (2.21), is computed in one
place: the controller's step (:mod:`onboard.control.controller`), which also
substitutes the NC scheme's desired values for absent peers (4.32).

``F_Fp`` has the platform's origin and yaw and zero roll/pitch; it is the
same frame on every agent, so the ``ζⱼ`` of all agents can be stacked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.messages import AgentInfo
from onboard.model.geometry import joint_positions
from onboard.model.params import RobotParams
from onboard.model.rotations import rot_to_quat

Array = NDArray[np.float64]

__all__ = [
    "AgentState",
    "leg_angle",
    "flat_rotation",
    "platform_roll_pitch",
    "reconstruct_agent",
]


@dataclass(frozen=True)
class AgentState:
    """What agent i reconstructs from its own sensors."""

    theta_rad: float
    platform_roll_rad: float
    platform_pitch_rad: float
    R_fp_p: Array  #: ᶠᵖR_p = Ry(ϑ_p) Rx(φ_p)
    T_fp_b: Array  #: ᶠᵖT_bᵢ (4.22)
    v_fp_mps: Array  #: ᶠᵖvᵢ (4.23)
    zeta: AgentInfo  #: ζᵢ (4.36): θᵢ, ᶠᵖvᵢ, ᶠᵖqᵢ, f_t,iᵈ, platform roll/pitch (4.21)


def _angle(u: Array, v: Array) -> float:
    ux, uy, uz = float(u[0]), float(u[1]), float(u[2])
    vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), ux * vx + uy * vy + uz * vz)


def leg_angle(params: RobotParams, i: int, p_i: ArrayLike, anchors: Array | None = None) -> float:
    """θᵢ from ᵖpᵢ: angle between ``ᵖr_AᵢBᵢ = ᵖpᵢ − ᵖp_Aᵢ`` and ``ᵖp_Aᵢ`` (4.17–4.18), via atan2.

    ``anchors`` (n,3) = ``joint_positions(params)`` may be passed to save its computation.
    """
    pa = (joint_positions(params) if anchors is None else anchors)[i]
    return _angle(np.asarray(p_i, dtype=float) - pa, pa)


def flat_rotation(roll: float, pitch: float) -> Array:
    """``Ry(ϑ) Rx(φ)``: an orientation seen from its flat frame (4.19)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    return np.array([[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]])


def platform_roll_pitch(R_fi_i: Array, R_p_i: Array) -> tuple[float, float]:
    """Platform roll, pitch in ``F_Fp`` from ``ᶠⁱRᵢ`` and ``ᵖRᵢ``: ``ᶠⁱR_p = ᶠⁱRᵢ ᵖRᵢᵀ`` (4.20, 4.21)."""
    R = R_fi_i @ R_p_i.T
    return math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0])))


def reconstruct_agent(
    params: RobotParams,
    i: int,
    T_pb: Array,
    roll_rad: float,
    pitch_rad: float,
    v_body_mps: ArrayLike,
    stamp_s: float,
    thrust_n: float = 0.0,
    valid: bool = True,
    anchors: Array | None = None,
) -> AgentState:
    """Agent i's part of the state from ``ᵖT_bᵢ`` (EKF), its IMU roll/pitch and body velocity ``ᵇⁱvᵢ``.

    ``roll_rad``/``pitch_rad`` are the ZYX roll/pitch of the multirotor from
    its own attitude estimate (their yaw frame ``F_0i`` is irrelevant).
    """
    R_p_i = T_pb[:3, :3]
    p_i = T_pb[:3, 3]
    theta = leg_angle(params, i, p_i, anchors)  # (4.17, 4.18)
    R_fi_i = flat_rotation(roll_rad, pitch_rad)  # (4.19)
    phi_p, th_p = platform_roll_pitch(R_fi_i, R_p_i)  # (4.20, 4.21)
    R_fp_p = flat_rotation(phi_p, th_p)
    T_fp_b = np.eye(4)
    R_fp_i = R_fp_p @ R_p_i  # (4.22) with ᶠᵖT_p = [ᶠᵖR_p, 0]
    T_fp_b[:3, :3] = R_fp_i
    T_fp_b[:3, 3] = R_fp_p @ p_i
    v_fp = R_fp_i @ np.asarray(v_body_mps, dtype=float)  # (4.23)
    q_fp = rot_to_quat(R_fp_i)
    if q_fp[0] < 0:
        q_fp = -q_fp
    z = AgentInfo(
        agent=i, theta_rad=theta, v_fp_mps=(float(v_fp[0]), float(v_fp[1]), float(v_fp[2])),
        q_fp=(float(q_fp[0]), float(q_fp[1]), float(q_fp[2]), float(q_fp[3])), thrust_n=float(thrust_n),
        platform_rp_rad=(phi_p, th_p), valid=bool(valid), stamp_s=float(stamp_s),
    )
    return AgentState(theta, phi_p, th_p, R_fp_p, T_fp_b, v_fp, z)
