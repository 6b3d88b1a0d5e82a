"""Robot state reconstruction from onboard estimates (thesis 4.2.3, 4.3.1).

On agent *i*, from the filtered ``ᵖT_bᵢ`` (EKF), its own IMU attitude and
body velocity:

* leg angle ``θᵢ`` (4.17–4.18);
* platform roll/pitch in the flat frame ``F_Fp`` (4.19–4.21) and ``ᶠᵖR_p``;
* ``ᶠᵖT_bᵢ = ᶠᵖT_p ᵖT_bᵢ`` (4.22) and ``ᶠᵖvᵢ = ᶠᵖRᵢ ᵇⁱvᵢ`` (4.23);
* the information vector ``ζᵢ = [θᵢ, ᶠᵖvᵢ, ᶠᵖqᵢ, f_t,iᵈ]`` (4.31, 4.36).

Then, with the peers' ``ζⱼ``, the robot state ``q = [0₃, ᶠᵖq_p, θ]`` (4.24),
``ν = J⁺ ᶠᵖv`` (forward kinematics 2.21 in ``F_Fp``) and the teleoperable
set ``χ = [ᶠᵖv_p, ᶠᵖψ̇_p, ᶠᵖϑ_p, ᶠᵖφ_p, θ]`` (4.25).

``F_Fp`` has the platform's origin and yaw and zero roll/pitch; it is the
same frame on every agent, so the ``ζⱼ`` of all agents can be stacked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.model.geometry import frames, joint_positions
from onboard.model.kinematics import jacobian
from onboard.model.params import RobotParams
from onboard.model.rotations import euler_zyx_to_quat, rot_to_quat

Array = NDArray[np.float64]

__all__ = [
    "Zeta",
    "AgentState",
    "RobotState",
    "leg_angle",
    "flat_rotation",
    "platform_roll_pitch",
    "reconstruct_agent",
    "robot_state",
]


@dataclass(frozen=True)
class Zeta:
    """Information vector ζᵢ of agent ``agent`` (4.36; 4.31 is its first 4 entries)."""

    agent: int
    stamp_s: float
    theta_rad: float  #: θᵢ (4.18)
    v_fp_mps: Array  #: ᶠᵖvᵢ (3,) (4.23)
    q_fp: Array  #: ᶠᵖqᵢ (4,) attitude of multirotor i in F_Fp, w first
    thrust_n: float = 0.0  #: last commanded thrust magnitude f_t,iᵈ (4.30)
    platform_rp_rad: tuple[float, float] = (0.0, 0.0)  #: this agent's ᶠᵖφ_p, ᶠᵖϑ_p (4.21)
    valid: bool = True  #: False while the agent's estimate is stale

    def vector(self) -> Array:
        """``[θ, ᶠᵖv(3), ᶠᵖq(4), f_t]`` (9,) as in (4.36)."""
        return np.concatenate(([self.theta_rad], self.v_fp_mps, self.q_fp, [self.thrust_n]))


@dataclass(frozen=True)
class AgentState:
    """What agent i reconstructs from its own sensors."""

    theta_rad: float
    platform_roll_rad: float
    platform_pitch_rad: float
    R_fp_p: Array  #: ᶠᵖR_p = Ry(ϑ_p) Rx(φ_p)
    T_fp_b: Array  #: ᶠᵖT_bᵢ (4.22)
    v_fp_mps: Array  #: ᶠᵖvᵢ (4.23)
    zeta: Zeta


@dataclass(frozen=True)
class RobotState:
    """Reconstructed robot state (4.24, 2.21, 4.25) on one agent."""

    q: Array  #: [0₃, ᶠᵖq_p, θ] (7+n,)
    nu: Array  #: [ᶠᵖv_p, ᵖω_p, θ̇] (6+n,)
    chi: Array  #: [ᶠᵖv_p(3), ᶠᵖψ̇_p, ᶠᵖϑ_p, ᶠᵖφ_p, θ(n)] (6+n,)
    missing: tuple[int, ...]  #: peers whose ζ was absent or invalid (their θ/v were substituted)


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
    z = Zeta(i, float(stamp_s), theta, v_fp, q_fp, float(thrust_n), (phi_p, th_p), bool(valid))
    return AgentState(theta, phi_p, th_p, R_fp_p, T_fp_b, v_fp, z)


def robot_state(params: RobotParams, own: AgentState, peers: Sequence[Zeta | None]) -> RobotState:
    """Robot state on agent ``own.zeta.agent`` from its own estimate and the peers' ζⱼ.

    ``peers`` has one entry per agent (the own entry is ignored).  A peer that
    is ``None`` or not ``valid`` is replaced by the own leg angle and zero
    velocity and listed in ``missing`` — the NC-controller instead passes ζⱼᵈ
    built from the desired state (Section 4.3.2).
    """
    n = params.n
    if len(peers) != n:
        raise ValueError(f"peers: expected {n} entries (one per agent), got {len(peers)}")
    me = own.zeta.agent
    theta = np.empty(n)
    v = np.zeros(3 * n)
    missing = []
    for j in range(n):
        zj = own.zeta if j == me else peers[j]
        if zj is None or not zj.valid:
            theta[j] = own.theta_rad
            missing.append(j)
            continue
        theta[j] = zj.theta_rad
        v[3 * j : 3 * j + 3] = zj.v_fp_mps
    phi, th = own.platform_roll_rad, own.platform_pitch_rad
    q_fp_p = euler_zyx_to_quat(phi, th, 0.0)  # quaternion of ᶠᵖR_p = Ry(ϑ) Rx(φ)
    q = np.concatenate((np.zeros(3), q_fp_p, theta))  # (4.24)
    J = jacobian(params, frames(params, q))
    nu = np.linalg.solve(J, v) if J.shape[0] == J.shape[1] else np.linalg.lstsq(J, v, rcond=None)[0]  # (2.21)
    # yaw rate: third row of D⁻¹ with ω = D η̇ (A.78): ψ̇ = (sin φ ω_y + cos φ ω_z) / cos ϑ
    psi_dot = (math.sin(phi) * nu[4] + math.cos(phi) * nu[5]) / math.cos(th)
    chi = np.concatenate((nu[0:3], [psi_dot, th, phi], theta))  # (4.25)
    return RobotState(q, nu, chi, tuple(missing))
