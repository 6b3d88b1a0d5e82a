"""A simulated bench calibration: the platform still and level, each multirotor tilted by hand.

For tests and the performance figures: the true ``ᵇT_C`` / ``ᵖT_M`` (e.g. Table
D.1 perturbed) give each camera frame's ``ᶜT_M = ᵇT_C⁻¹ ᵖT_b⁻¹ ᵖT_M`` (4.2);
the frame is rendered (:func:`onboard.estimation.render.render_marker`, the
camera model of the simulator) and detected by the agent's detector
(:class:`onboard.estimation.aruco.MarkerDetector`), so the marker poses carry
the detector's real errors, IPPE flips included.  PX4's attitude is the true
one in a world of arbitrary yaw, with noise, at its own rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from onboard.estimation.aruco import MarkerDetector
from onboard.estimation.config import CameraConfig, MarkerConfig
from onboard.estimation.render import Effects, render_marker
from onboard.estimation.synthetic import camera_facing_yaw
from onboard.model import RobotParams
from onboard.model.geometry import frames

Array = NDArray[np.float64]

__all__ = ["BenchSequence", "bench_sequence", "joint_position", "perturb"]


def joint_position(params: RobotParams, agent: int, theta_rad: float) -> Array:
    """``ᵖp_Jᵢ``: the spherical joint of leg ``agent`` at leg angle θ in the platform frame (2.5, 2.9)."""
    q = np.concatenate((np.zeros(3), [1.0, 0.0, 0.0, 0.0], np.full(params.n, float(theta_rad))))
    return frames(params, q).r_pb[agent].copy()


def perturb(T: Array, rng: np.random.Generator, rot_deg: float, pos_m: float) -> Array:
    """``T`` moved by a random rotation of ``rot_deg`` and a random translation of ``pos_m``."""
    ax = rng.normal(size=3)
    dp = rng.normal(size=3)
    out = T.copy()
    out[:3, :3] = T[:3, :3] @ Rotation.from_rotvec(ax / np.linalg.norm(ax) * np.radians(rot_deg)).as_matrix()
    out[:3, 3] = T[:3, 3] + dp / np.linalg.norm(dp) * pos_m
    return out


@dataclass(frozen=True)
class BenchSequence:
    """One agent's recording: attitude series (PX4 rate) and marker poses (camera frames detected)."""

    t_att: Array  # (M,) s
    q_att: Array  # (M,4) body in world, w first (z-up world of arbitrary yaw)
    t_cam: Array  # (K,) s, frames where the marker was detected
    T_cm: Array  # (K,4,4) detected ᶜT_M
    frames: int  # camera frames rendered
    R_true: Array  # (K,3,3) true attitudes at t_cam (same world as q_att)


def bench_sequence(params: RobotParams, agent: int, body_T_cam: Array, platform_T_marker: Array,
                   camera: CameraConfig, marker: MarkerConfig, theta_rad: float = np.radians(45.0),
                   duration_s: float = 30.0, cam_hz: float = 20.0, att_hz: float = 50.0,
                   amp_deg: tuple[float, float, float] = (18.0, 18.0, 18.0), att_noise_deg: float = 0.1,
                   image_noise: float = 2.0, seed: int = 0, detector: MarkerDetector | None = None) -> BenchSequence:
    """Hand tilting about the joint: smooth motion (0.12–0.35 Hz) with ``amp_deg`` about body x, y, z."""
    rng = np.random.default_rng(seed)
    J = joint_position(params, agent, theta_rad)
    yaw0 = camera_facing_yaw(body_T_cam, np.eye(3), J, platform_T_marker[:3, 3])
    R0 = Rotation.from_euler("z", yaw0).as_matrix()
    # distinct frequencies per axis (a person alternates roll, pitch and yaw), so the axes decorrelate
    f = np.stack((rng.permutation([0.13, 0.2, 0.29]), rng.permutation([0.17, 0.25, 0.34])), 1)
    f = f * rng.uniform(0.9, 1.1, size=(3, 2))
    ph = rng.uniform(0, 2 * np.pi, size=(3, 2))
    amp = np.radians(np.asarray(amp_deg))

    def R_at(t: Array) -> Array:
        rv = np.stack([amp[j] * 0.6 * (np.sin(2 * np.pi * f[j, 0] * t + ph[j, 0])
                                       + 0.6 * np.sin(2 * np.pi * f[j, 1] * t + ph[j, 1])) for j in range(3)], -1)
        return np.einsum("ij,njk->nik", R0, Rotation.from_rotvec(rv).as_matrix())

    world_yaw = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi)).as_matrix()  # PX4's heading reference
    t_att = np.arange(0.0, duration_s, 1.0 / att_hz)
    R_att = np.einsum("ij,njk->nik", world_yaw, R_at(t_att))
    noise = Rotation.from_rotvec(rng.normal(0, np.radians(att_noise_deg), (len(t_att), 3))).as_matrix()
    q_att = Rotation.from_matrix(np.einsum("nij,njk->nik", R_att, noise)).as_quat()[:, [3, 0, 1, 2]]
    t_cam = np.arange(0.0, duration_s, 1.0 / cam_hz) + 0.5 / att_hz
    t_cam = t_cam[t_cam < t_att[-1]]
    Rc = R_at(t_cam)
    det = detector or MarkerDetector(camera, marker, fast_first=False)
    Xi = np.linalg.inv(body_T_cam)
    T_out, t_out, R_out = [], [], []
    prev = None
    for k, (t, R) in enumerate(zip(t_cam, Rc)):
        T_pb = np.eye(4)
        T_pb[:3, :3], T_pb[:3, 3] = R, J
        T_true = Xi @ np.linalg.inv(T_pb) @ platform_T_marker
        img = render_marker(camera, marker, T_true, rng, Effects(noise_std=image_noise))
        poses = det.detect_all(img, marker.size_m)
        poses = [p for p in poses if p.marker_id == marker.id]
        if not poses:
            continue
        p = poses[0] if prev is None else poses[0].closest_to(prev)
        prev = p.T_cam_marker[:3, :3]
        T_out.append(p.T_cam_marker)
        t_out.append(t)
        R_out.append(world_yaw @ R)
    return BenchSequence(t_att, q_att, np.array(t_out), np.array(T_out).reshape(-1, 4, 4), len(t_cam),
                         np.array(R_out).reshape(-1, 3, 3))
