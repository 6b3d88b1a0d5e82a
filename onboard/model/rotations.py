"""Rotations and unit quaternions (thesis Appendix A), pure numpy.

Conventions (thesis A.1): quaternions are Hamilton, scalar first
``[q0, q1, q2, q3]``; ``R`` maps body coordinates to world coordinates
(A.38); ZYX Euler angles are ``[roll, pitch, yaw]`` with
``R = Rz(yaw) Ry(pitch) Rx(roll)`` (A.43).

This is the project's one rotation module: every other module (agent, link,
simulator, tools) calls it. The ``*_f`` helpers at the end take and return
plain float tuples, for the hot paths where numpy's call overhead dominates;
they compute the same formulas (pinned against scipy's ``Rotation`` in
``tests/model/test_rotations.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

#: Largest accepted deviation of ``|q|`` from 1 before a quaternion is refused.
QUAT_NORM_TOL = 1e-3


class QuaternionError(ValueError):
    """A quaternion is not finite or too far from unit norm to be trusted."""


def skew(v: ArrayLike) -> Array:
    """Skew-symmetric cross-product matrix ``[v]x`` (A.50)."""
    x, y, z = v  # type: ignore[misc]
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rot_x(a: float) -> Array:
    """Coordinate rotation about x (A.40)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> Array:
    """Coordinate rotation about y (A.41)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> Array:
    """Coordinate rotation about z (A.42)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_normalized(q: ArrayLike, tol: float = QUAT_NORM_TOL, name: str = "quaternion") -> Array:
    """Return ``q / |q|``; refuse non-finite input or ``||q| - 1| > tol``."""
    qa = np.asarray(q, dtype=float)
    if qa.shape != (4,) or not np.all(np.isfinite(qa)):
        raise QuaternionError(f"{name} must be 4 finite numbers, got {qa.tolist()}")
    nrm = math.sqrt(float(qa @ qa))
    if abs(nrm - 1.0) > tol:
        raise QuaternionError(f"{name} {qa.tolist()} has norm {nrm:.6g}, too far from 1 (tol {tol:g})")
    return qa / nrm


def quat_mul(a: ArrayLike, b: ArrayLike) -> Array:
    """Quaternion product ``a ∘ b`` (A.48)."""
    a0, a1, a2, a3 = a  # type: ignore[misc]
    b0, b1, b2, b3 = b  # type: ignore[misc]
    return np.array(
        [
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + b0 * a1 + a2 * b3 - a3 * b2,
            a0 * b2 + b0 * a2 + a3 * b1 - a1 * b3,
            a0 * b3 + b0 * a3 + a1 * b2 - a2 * b1,
        ]
    )


def quat_conj(q: ArrayLike) -> Array:
    """Conjugate (A.47); the inverse of a unit quaternion."""
    q0, q1, q2, q3 = q  # type: ignore[misc]
    return np.array([q0, -q1, -q2, -q3])


def quat_matrix(q: ArrayLike) -> Array:
    """``Q(q)`` with ``q ∘ p = Q(q) p`` (A.53)."""
    q0, q1, q2, q3 = q  # type: ignore[misc]
    return np.array([[q0, -q1, -q2, -q3], [q1, q0, -q3, q2], [q2, q3, q0, -q1], [q3, -q2, q1, q0]])


def quat_to_rot(q: ArrayLike) -> Array:
    """Rotation matrix of a unit quaternion (A.60)."""
    return np.array(quat_to_rot_f(q), dtype=float).reshape(3, 3)  # type: ignore[arg-type]


def quat_to_rot_f(q: tuple[float, ...]) -> tuple[float, ...]:
    """:func:`quat_to_rot` as 9 floats, row-major (A.60)."""
    q0, q1, q2, q3 = q
    return (
        q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2),
        2 * (q1 * q2 + q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2 * (q2 * q3 - q0 * q1),
        2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3,
    )


def rot_to_quat(R: ArrayLike) -> Array:
    """Unit quaternion (q0 >= 0) of a rotation matrix, best branch of (A.62–A.66)."""
    m = np.asarray(R, dtype=float)
    r11, r22, r33 = m[0, 0], m[1, 1], m[2, 2]
    tr = r11 + r22 + r33
    # Pick the numerically largest of 4q0², 4q1², 4q2², 4q3² (A.61).
    cand = (1 + tr, 1 + r11 - r22 - r33, 1 - r11 + r22 - r33, 1 - r11 - r22 + r33)
    k = int(np.argmax(cand))
    s = 2.0 * math.sqrt(max(cand[k], 1e-300))
    if k == 0:  # (A.62)
        q = [s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif k == 1:  # (A.63)
        q = [(m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif k == 2:  # (A.64)
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s]
    else:  # (A.65)
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4]
    qa = np.array(q)
    qa /= np.linalg.norm(qa)
    return -qa if qa[0] < 0 else qa


def quat_from_axis_angle(axis: ArrayLike, angle: float) -> Array:
    """Unit quaternion of a rotation by ``angle`` about ``axis`` (A.56)."""
    u = np.asarray(axis, dtype=float)
    u = u / np.linalg.norm(u)
    return np.concatenate(([math.cos(angle / 2)], math.sin(angle / 2) * u))


def euler_zyx_to_quat(roll: float, pitch: float, yaw: float) -> Array:
    """Quaternion of ZYX Euler angles, ``qz(yaw) ∘ qy(pitch) ∘ qx(roll)`` (A.70)."""
    return np.array(euler_zyx_to_quat_f(roll, pitch, yaw))


def euler_zyx_to_quat_f(roll: float, pitch: float, yaw: float) -> Quat:
    """:func:`euler_zyx_to_quat` as plain floats (A.70)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def rot_to_euler_zyx(R: ArrayLike) -> Array:
    """``[roll, pitch, yaw]`` of a rotation matrix (A.72, matrix form)."""
    m = np.asarray(R, dtype=float)
    return np.array(
        [
            math.atan2(m[2, 1], m[2, 2]),
            math.asin(max(-1.0, min(1.0, -m[2, 0]))),
            math.atan2(m[1, 0], m[0, 0]),
        ]
    )


def quat_to_euler_zyx(q: ArrayLike) -> Array:
    """``[roll, pitch, yaw]`` of a unit quaternion (A.72)."""
    return rot_to_euler_zyx(quat_to_rot(q))


def euler_zxz_to_rot(psi1: float, phi: float, psi2: float) -> Array:
    """Rotation of ZXZ Euler angles ``Rz(psi1) Rx(phi) Rz(psi2)`` (A.44)."""
    return rot_z(psi1) @ rot_x(phi) @ rot_z(psi2)


def rot_to_euler_zxz(R: ArrayLike) -> Array:
    """``[psi1, phi, psi2]`` of a rotation matrix (A.73, matrix form)."""
    m = np.asarray(R, dtype=float)
    return np.array(
        [
            math.atan2(m[0, 2], -m[1, 2]),
            math.acos(max(-1.0, min(1.0, m[2, 2]))),
            math.atan2(m[2, 0], m[2, 1]),
        ]
    )


def omega_from_quat_dot(q: ArrayLike, q_dot: ArrayLike) -> Array:
    """Body angular velocity from a quaternion rate, ``[0; ω] = 2 Q(q)ᵀ q̇`` (A.83)."""
    return 2.0 * (quat_matrix(q).T @ np.asarray(q_dot, dtype=float))[1:]


def quat_dot(q: ArrayLike, omega_body: ArrayLike) -> Array:
    """Quaternion rate ``q̇ = ½ q ∘ [0; ω]`` (A.84)."""
    return 0.5 * quat_mul(q, np.concatenate(([0.0], np.asarray(omega_body, dtype=float))))


def quat_integrate(q: ArrayLike, omega_body: ArrayLike, dt: float) -> Array:
    """Exact integration of a constant body rate over ``dt``: ``q ∘ exp(ω dt / 2)``."""
    w = np.asarray(omega_body, dtype=float)
    ang = float(np.linalg.norm(w)) * dt
    if ang < 1e-12:
        dq = np.array([1.0, *(0.5 * dt * w)])
    else:
        dq = quat_from_axis_angle(w, ang)
    out = quat_mul(q, dq)
    return out / np.linalg.norm(out)


def euler_rate_matrix_zyx(roll: float, pitch: float) -> Array:
    """``D`` with body ``ω = D η̇`` for ZYX angles ``η = [φ, ϑ, ψ]`` (A.78)."""
    sp, cp = math.sin(roll), math.cos(roll)
    st, ct = math.sin(pitch), math.cos(pitch)
    return np.array([[1.0, 0.0, -st], [0.0, cp, ct * sp], [0.0, -sp, ct * cp]])


def euler_rate_matrix_zyx_dot(roll: float, pitch: float, roll_dot: float, pitch_dot: float) -> Array:
    """Time derivative ``Ḋ`` of :func:`euler_rate_matrix_zyx` (A.82)."""
    sp, cp = math.sin(roll), math.cos(roll)
    st, ct = math.sin(pitch), math.cos(pitch)
    return np.array(
        [
            [0.0, 0.0, -ct * pitch_dot],
            [0.0, -roll_dot * sp, -pitch_dot * st * sp + roll_dot * ct * cp],
            [0.0, -roll_dot * cp, -pitch_dot * st * cp - roll_dot * ct * sp],
        ]
    )


# -- plain-float helpers (hot paths: the agent's tick, the MAVLink link) ------
Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


def rotate_f(q: tuple[float, ...], v: tuple[float, ...]) -> Vec3:
    """``R(q) v`` for a unit quaternion, w first (A.38, A.60), as floats."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 q_v × v ; v' = v + w t + q_v × t
    tx, ty, tz = 2 * (y * vz - z * vy), 2 * (z * vx - x * vz), 2 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


def rotate_inv_f(q: tuple[float, ...], v: tuple[float, ...]) -> Vec3:
    """``R(q)ᵀ v`` (the inverse rotation, A.47), as floats."""
    w, x, y, z = q
    return rotate_f((w, -x, -y, -z), v)


def yaw_f(q: tuple[float, ...]) -> float:
    """ZYX yaw of a unit quaternion (A.72): ``atan2(R₂₁, R₁₁)``."""
    q0, q1, q2, q3 = q
    return math.atan2(2.0 * (q1 * q2 + q0 * q3), q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3)


def roll_pitch_f(q: tuple[float, ...]) -> tuple[float, float]:
    """ZYX roll and pitch of a unit quaternion (A.72): ``atan2(R₃₂, R₃₃)``, ``−asin(R₃₁)``."""
    q0, q1, q2, q3 = q
    r31 = 2.0 * (q1 * q3 - q0 * q2)
    r32 = 2.0 * (q2 * q3 + q0 * q1)
    r33 = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
    return math.atan2(r32, r33), -math.asin(max(-1.0, min(1.0, r31)))


def body_z_f(q: tuple[float, ...]) -> Vec3:
    """Third column of ``R(q)`` (A.60): the body z axis, i.e. the thrust direction."""
    q0, q1, q2, q3 = q
    return (2.0 * (q1 * q3 + q0 * q2), 2.0 * (q2 * q3 - q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3)


def unit_f(q: tuple[float, ...], default: Quat = (1.0, 0.0, 0.0, 0.0)) -> Quat:
    """``q / |q|`` as floats; ``default`` if ``q`` is not 4 finite numbers of norm > 0.5."""
    if len(q) != 4:
        return default
    w, x, y, z = (float(c) for c in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not (math.isfinite(n) and n > 0.5):
        return default
    return (w / n, x / n, y / n, z / n)


def level_with_yaw_f(q: tuple[float, ...]) -> Quat:
    """The level attitude (zero roll and pitch) with the heading of ``q``."""
    h = 0.5 * yaw_f(q)
    return (math.cos(h), 0.0, 0.0, math.sin(h))
