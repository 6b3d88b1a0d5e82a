"""Homogeneous transforms and the camera/marker chain of Section 4.2.1.

``ᵖT_bᵢ = ᵖT_M · ᴹT_Cᵢ · ᶜⁱT_bᵢ`` (4.2) with ``ᴹT_C = ᶜT_M⁻¹`` and
``ᶜT_b = ᵇT_C⁻¹`` (4.3).  The fixed transforms come from Table D.1
(:class:`onboard.estimation.config.FixedTransform`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from onboard.model.rotations import quat_to_rot, rot_to_quat

Array = NDArray[np.float64]

__all__ = ["hom", "inv", "platform_T_body", "cam_T_marker", "pose_to_vec", "vec_to_pose", "rot_angle", "rotvec_of"]


def hom(R: Array, p: Array) -> Array:
    """4x4 homogeneous matrix of rotation ``R`` and translation ``p`` (4.1)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def inv(T: Array) -> Array:
    """Inverse of a rigid transform, ``[Rᵀ, -Rᵀp]`` (4.3)."""
    R = T[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def platform_T_body(T_cam_marker: Array, body_T_cam: Array, platform_T_marker: Array) -> Array:
    """``ᵖT_bᵢ = ᵖT_M (ᶜT_M)⁻¹ (ᵇT_C)⁻¹`` (4.2)."""
    return platform_T_marker @ inv(T_cam_marker) @ inv(body_T_cam)


def cam_T_marker(platform_T_body_: Array, body_T_cam: Array, platform_T_marker: Array) -> Array:
    """Inverse use of (4.2): the ``ᶜT_M`` a camera sees for a given ``ᵖT_bᵢ`` (simulator, tests)."""
    return inv(body_T_cam) @ inv(platform_T_body_) @ platform_T_marker


def pose_to_vec(T: Array) -> Array:
    """``[ᵖp, ᵖq]`` (7,) of a transform, quaternion w first with w >= 0 (4.4)."""
    q = rot_to_quat(T[:3, :3])
    if q[0] < 0:
        q = -q
    return np.concatenate((T[:3, 3], q))


def vec_to_pose(x: Array) -> Array:
    """Transform of ``[p, q]`` (the quaternion need not be exactly unit)."""
    q = np.asarray(x[3:7], float)
    return hom(quat_to_rot(q / np.linalg.norm(q)), np.asarray(x[:3], float))


def rotvec_of(R: Array) -> Array:
    """Rotation vector (axis·angle, rad) of a rotation matrix."""
    c = (np.trace(R) - 1.0) / 2.0
    ang = float(np.arccos(min(1.0, max(-1.0, c))))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = np.linalg.norm(w)
    if s < 1e-12:
        if ang < 1e-6:
            return 0.5 * w
        # angle ≈ π: axis from the symmetric part
        M = (R + np.eye(3)) / 2.0
        k = int(np.argmax(np.diag(M)))
        axis = M[:, k] / np.sqrt(max(M[k, k], 1e-300))
        return axis * ang
    return w / s * ang


def rot_angle(Ra: Array, Rb: Array) -> float:
    """Angle [rad] of the rotation between ``Ra`` and ``Rb``."""
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.arccos(min(1.0, max(-1.0, c))))
