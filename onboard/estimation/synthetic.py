"""Ground-truth motion of a hovering FPR for estimation tests and benchmarks.

:func:`hover_truth` samples a smooth, known motion of the robot (leg angles,
platform roll/pitch/yaw and multirotor attitudes oscillating about a hover
configuration) and returns, for every agent, everything its sensors would
see: ``ᵖT_bᵢ`` (the EKF's state, 4.4), the body angular rate ``ᵇⁱωᵢ`` (gyro,
4.6) and body velocity ``ᵇⁱvᵢ`` (4.23), its attitude in a yaw-rotated local
frame ``F_0i`` (onboard IMU, Section 4.2.3).  Each multirotor's yaw is chosen
so that its camera (``ᵇT_C`` of Table D.1) looks at the marker.

:func:`perturb_pose` adds the detection error used to emulate thesis-like
ArUco errors (Table 4.6) before rendering.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.estimation.transforms import hom, rotvec_of
from onboard.model import RobotParams
from onboard.model.geometry import frames
from onboard.model.rotations import euler_zyx_to_quat, quat_from_axis_angle, quat_to_rot, rot_z

Array = NDArray[np.float64]

__all__ = ["HoverTruth", "hover_truth", "perturb_pose", "camera_facing_yaw"]


@dataclass(frozen=True)
class HoverTruth:
    """Sampled ground truth; arrays indexed ``[k]`` (time) and ``[k, i]`` (agent)."""

    t: Array  #: (N,) s
    q: Array  #: (N, 7+n) generalized coordinates in the world frame
    nu: Array  #: (N, 6+n) generalized velocity (finite differences)
    R_quads: Array  #: (N, n, 3, 3) multirotor attitudes in the world
    p_quads: Array  #: (N, n, 3)
    T_pb: Array  #: (N, n, 4, 4) ᵖT_bᵢ
    omega_body: Array  #: (N, n, 3) ᵇⁱωᵢ, exact average rate over [t_k, t_k+1]
    v_body: Array  #: (N, n, 3) ᵇⁱvᵢ
    R_local: Array  #: (N, n, 3, 3) attitude in the agent's own yaw-offset frame F_0i
    v_world: Array  #: (N, n, 3)


def camera_facing_yaw(body_T_cam: Array, R_tilt: Array, p_quad: Array, p_target: Array) -> float:
    """Yaw of a multirotor (tilt ``R_tilt`` = Ry Rx) that points its camera axis's azimuth at ``p_target``."""
    c = R_tilt @ body_T_cam[:3, 2]
    d = p_target - p_quad
    return float(np.arctan2(d[1], d[0]) - np.arctan2(c[1], c[0]))


def hover_truth(
    params: RobotParams,
    body_T_cam: Array,
    duration_s: float = 20.0,
    rate_hz: float = 200.0,
    theta0_deg: float = 50.0,
    theta_amp_deg: float = 3.0,
    platform_amp_deg: float = 3.0,
    quad_tilt_amp_deg: float = 4.0,
    yaw_rate_dps: float = 5.0,
    platform_roll_pitch_deg: tuple[float, float] = (0.0, 0.0),
    seed: int = 0,
) -> HoverTruth:
    """Smooth hover motion about leg angle ``theta0_deg``; frequencies 0.1–0.9 Hz, random phases."""
    rng = np.random.default_rng(seed)
    n = params.n
    t = np.arange(0.0, duration_s + 1.0 / rate_hz, 1.0 / rate_hz)
    N = t.size
    ph = rng.uniform(0, 2 * np.pi, size=(8, n))
    w = 2 * np.pi
    th = np.radians(theta0_deg) + np.radians(theta_amp_deg) * np.sin(w * 0.15 * t[:, None] + ph[0])
    roll_p = np.radians(platform_roll_pitch_deg[0]) + np.radians(platform_amp_deg) * np.sin(w * 0.11 * t + ph[1, 0])
    pitch_p = np.radians(platform_roll_pitch_deg[1]) + np.radians(platform_amp_deg) * np.sin(w * 0.13 * t + ph[2, 0])
    yaw_p = np.radians(yaw_rate_dps) * t + ph[3, 0]
    pos_p = np.stack([0.3 * np.sin(w * 0.05 * t), 0.2 * np.sin(w * 0.07 * t), 1.5 + 0.1 * np.sin(w * 0.09 * t)], 1)
    q = np.zeros((N, 7 + n))
    R_q = np.zeros((N, n, 3, 3))
    p_q = np.zeros((N, n, 3))
    T_pb = np.zeros((N, n, 4, 4))
    a = np.radians(quad_tilt_amp_deg)
    yaw0 = np.zeros(n)
    for k in range(N):
        quat_p = euler_zyx_to_quat(roll_p[k], pitch_p[k], yaw_p[k])
        q[k] = np.concatenate((pos_p[k], quat_p, th[k]))
        fr = frames(params, q[k])
        Rp = fr.R_p
        pq = pos_p[k] + fr.r_pb @ Rp.T
        p_q[k] = pq
        for i in range(n):
            r = a * np.sin(w * 0.7 * t[k] + ph[4, i])
            p = a * np.sin(w * 0.9 * t[k] + ph[5, i])
            Rt = quat_to_rot(euler_zyx_to_quat(r, p, 0.0))
            if k == 0:
                yaw0[i] = camera_facing_yaw(body_T_cam, Rt, pq[i], pos_p[k]) - yaw_p[0]
            yaw = yaw_p[k] + yaw0[i] + np.radians(2.0) * np.sin(w * 0.3 * t[k] + ph[6, i])
            R_q[k, i] = rot_z(yaw) @ Rt
            T_pb[k, i] = hom(Rp.T @ R_q[k, i], Rp.T @ (pq[i] - pos_p[k]))
    dt = 1.0 / rate_hz
    omega = np.zeros((N, n, 3))
    for k in range(N - 1):
        for i in range(n):
            omega[k, i] = rotvec_of(R_q[k, i].T @ R_q[k + 1, i]) / dt
    omega[-1] = omega[-2]
    v_w = np.gradient(p_q, dt, axis=0)
    v_b = np.einsum("knji,knj->kni", R_q, v_w)  # Rᵀ v
    # own local frames F_0i: rotated by an unknown constant yaw per agent
    offs = rng.uniform(-np.pi, np.pi, size=n)
    R_loc = np.einsum("nij,knjl->knil", np.stack([rot_z(o) for o in offs]), R_q)
    nu = np.zeros((N, 6 + n))
    nu[:, 0:3] = np.gradient(pos_p, dt, axis=0)
    for k in range(N - 1):
        Ra, Rb = quat_to_rot(q[k, 3:7]), quat_to_rot(q[k + 1, 3:7])
        nu[k, 3:6] = rotvec_of(Ra.T @ Rb) / dt
    nu[-1, 3:6] = nu[-2, 3:6]
    nu[:, 6:] = np.gradient(th, dt, axis=0)
    return HoverTruth(t, q, nu, R_q, p_q, T_pb, omega, v_b, R_loc, v_w)


def perturb_pose(T: Array, rng: np.random.Generator, sigma_pos_m: float, sigma_rot_rad: float) -> Array:
    """``T`` with Gaussian position (per axis) and rotation-vector (per axis) errors."""
    dp = rng.normal(0.0, sigma_pos_m, 3)
    dr = rng.normal(0.0, sigma_rot_rad, 3)
    ang = float(np.linalg.norm(dr))
    Rd = quat_to_rot(quat_from_axis_angle(dr, ang)) if ang > 0 else np.eye(3)
    return hom(T[:3, :3] @ Rd, T[:3, 3] + dp)


