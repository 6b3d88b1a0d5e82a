"""From a thrust vector fᵢ to the quadrotor's thrust/attitude setpoint.

1. **Saturation** to the available thrust set of a quadrotor: magnitude
   ``|f| <= f_max`` and tilt from the vertical ``γ <= γ_max`` (paper sec. 4:
   ``params.thrust_max``, ``params.tilt_max``). A vector outside the set is
   replaced by its Euclidean projection onto it (the nearest available
   thrust): onto the cone boundary when tilted too far, to zero when it
   points away from the cone, then clipped in magnitude.
2. **Thrust magnitude and attitude** (3.36–3.38): ``f_t = |f|``,
   ``z = f/|f|``, ``x' = l × z`` (l: unit leg direction A_iB_i),
   ``x = AxisAngle(z, β − π/2) x'``, ``R = [x, z × x, z]``.
3. **Yaw re-basing** (4.38): roll and pitch of ``ᶠᵖ𝔮ᵈ`` are kept, the yaw is
   ``⁰ⁱψᵈ = ⁰ⁱψ + (ᶠᵖψᵈ − ᶠᵖψ)`` (own measured yaw in its local frame plus
   the yaw correction computed in F_Fp), giving ``⁰ⁱ𝔮ᵈ``.
4. **Normalised thrust** ``u_f = f_t / f_max(V)`` (C.1) with
   ``f_max(V) = a_f V + b_f`` (C.2), clipped to [0, 1] (flagged).

Frames: z-up world (F_Fp, or the quadrotor's local z-up frame F_0i for the
re-based attitude) and z-up body frame (thrust along +z), as in the thesis.
Quaternions are Hamilton, w first. Nothing here knows about NED/FRD.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


Array = NDArray[np.float64]

__all__ = [
    "Setpoint",
    "attitude_from_thrust",
    "normalised_thrust",
    "quat_from_rotation",
    "rebase_yaw",
    "saturate_f",
    "saturate_thrusts",
    "setpoint",
    "setpoint_f",
]

_TINY = 1e-9


def wrap_angle(a: float) -> float:
    """Angle wrapped to (−π, π]."""
    return math.pi - (math.pi - a) % (2.0 * math.pi)


def saturate_thrusts(f: Array, f_max: float, tilt_max: float) -> tuple[Array, Array]:
    """Project thrust vectors ``f`` (n, 3) onto the available thrust set.

    Returns ``(f_sat, saturated)`` with ``saturated`` a boolean (n,) array.
    """
    out, sat = saturate_f(np.asarray(f, dtype=float).tolist(), f_max, tilt_max)
    return np.array(out, dtype=float).reshape(-1, 3), np.array(sat, dtype=bool)


def saturate_f(
    f: list[list[float]], f_max: float, tilt_max: float
) -> tuple[list[tuple[float, float, float]], list[bool]]:
    """:func:`saturate_thrusts` on plain floats: rows ``(fx, fy, fz)`` in, ``(f_sat, saturated)`` lists out."""
    st, ct = math.sin(tilt_max), math.cos(tilt_max)
    tan_max = st / ct
    out: list[tuple[float, float, float]] = []
    sat: list[bool] = []
    for fx, fy, fz in f:
        s = False
        fxy = math.hypot(fx, fy)
        if fxy > tan_max * fz:  # tilt γ = atan2(|f_xy|, f_z) beyond γ_max (also f_z <= 0)
            # Projection onto the boundary ray: |f| cos(γ − γ_max) = f_z cos γ_max + |f_xy| sin γ_max;
            # <= 0 means f is in the polar cone and projects to zero.
            length = max(fz * ct + fxy * st, 0.0)
            if fxy > _TINY:
                fx, fy = length * st * fx / fxy, length * st * fy / fxy
            else:
                fx = fy = 0.0
            fz = length * ct
            s = True
        mag = math.sqrt(fx * fx + fy * fy + fz * fz)
        if mag > f_max:
            r = f_max / mag
            fx, fy, fz = fx * r, fy * r, fz * r
            s = True
        out.append((fx, fy, fz))
        sat.append(s)
    return out, sat


Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def _quat_of_columns(x: Vec3, y: Vec3, z: Vec3) -> Quat:
    """Unit quaternion (w >= 0) of ``R = [x, y, z]`` (columns), scalar math (A.61–A.66)."""
    (r11, r21, r31), (r12, r22, r32), (r13, r23, r33) = x, y, z
    tr = r11 + r22 + r33
    if tr >= r11 and tr >= r22 and tr >= r33:
        s = 2.0 * math.sqrt(max(1.0 + tr, 1e-300))
        q = (0.25 * s, (r32 - r23) / s, (r13 - r31) / s, (r21 - r12) / s)
    elif r11 >= r22 and r11 >= r33:
        s = 2.0 * math.sqrt(max(1.0 + r11 - r22 - r33, 1e-300))
        q = ((r32 - r23) / s, 0.25 * s, (r12 + r21) / s, (r13 + r31) / s)
    elif r22 >= r33:
        s = 2.0 * math.sqrt(max(1.0 - r11 + r22 - r33, 1e-300))
        q = ((r13 - r31) / s, (r12 + r21) / s, 0.25 * s, (r23 + r32) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 - r11 - r22 + r33, 1e-300))
        q = ((r21 - r12) / s, (r13 + r31) / s, (r23 + r32) / s, 0.25 * s)
    nrm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = -1.0 if q[0] < 0.0 else 1.0
    return (sign * q[0] / nrm, sign * q[1] / nrm, sign * q[2] / nrm, sign * q[3] / nrm)


def quat_from_rotation(R: Array) -> Array:
    """Unit quaternion (w >= 0) of a rotation matrix, Shepperd's branch choice
    (as :func:`onboard.model.rotations.rot_to_quat`, A.61–A.66; scalar math)."""
    (r11, r12, r13), (r21, r22, r23), (r31, r32, r33) = R.tolist()
    return np.array(_quat_of_columns((r11, r21, r31), (r12, r22, r32), (r13, r23, r33)))


def _attitude(f: Array, leg_dir: Array, beta: float) -> tuple[float, Vec3, Vec3, Vec3]:
    """``(f_t, x, y, z)``: thrust and the columns of R (3.36–3.38), see :func:`attitude_from_thrust`."""
    fx, fy, fz = np.asarray(f, dtype=float).tolist()
    lx, ly, lz = np.asarray(leg_dir, dtype=float).tolist()
    return _attitude_f(fx, fy, fz, lx, ly, lz, beta)


def _attitude_f(
    fx: float, fy: float, fz: float, lx: float, ly: float, lz: float, beta: float
) -> tuple[float, Vec3, Vec3, Vec3]:
    """:func:`_attitude` on plain floats."""
    ft = math.sqrt(fx * fx + fy * fy + fz * fz)
    if ft > _TINY:
        z = (fx / ft, fy / ft, fz / ft)  # (3.36)
    else:
        z = (0.0, 0.0, 1.0)
    xp = (ly * z[2] - lz * z[1], lz * z[0] - lx * z[2], lx * z[1] - ly * z[0])  # x' = l × z (3.37)
    nx = math.sqrt(xp[0] ** 2 + xp[1] ** 2 + xp[2] ** 2)
    if nx < 1e-6:  # leg along the thrust: any x ⟂ z will do; take e_x ⟂ z
        xp = (1.0 - z[0] * z[0], -z[0] * z[1], -z[0] * z[2])
        nx = math.sqrt(xp[0] ** 2 + xp[1] ** 2 + xp[2] ** 2)
        if nx < 1e-6:
            xp, nx = (0.0, 1.0, 0.0), 1.0
    xp = (xp[0] / nx, xp[1] / nx, xp[2] / nx)
    a = beta - 0.5 * math.pi  # AxisAngle(z, β − π/2) x', x' ⟂ z (Rodrigues) (3.37)
    ca, sa = math.cos(a), math.sin(a)
    zxp = (z[1] * xp[2] - z[2] * xp[1], z[2] * xp[0] - z[0] * xp[2], z[0] * xp[1] - z[1] * xp[0])
    x = (ca * xp[0] + sa * zxp[0], ca * xp[1] + sa * zxp[1], ca * xp[2] + sa * zxp[2])
    y = (z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0])
    return ft, x, y, z


def attitude_from_thrust(f: Array, leg_dir: Array, beta: float) -> tuple[float, Array]:
    """``(f_t, R)`` from a thrust vector and the unit leg direction, both in F_Fp (3.36–3.38).

    Degenerate cases stay finite: ``f ≈ 0`` gives ``z`` = vertical, and
    ``l ∥ z`` uses the horizontal x axis of F_Fp rotated into the plane ⟂ z.
    """
    ft, x, y, z = _attitude(f, leg_dir, beta)
    R = np.array([[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]])  # (3.38)
    return ft, R


def _rebase_yaw(quat_fp_d: Quat, yaw_fp_d: float, yaw_fp: float, yaw_local: float) -> tuple[Quat, float]:
    delta = yaw_local - yaw_fp
    c, s = math.cos(0.5 * delta), math.sin(0.5 * delta)
    w, x, y, z = quat_fp_d
    quat = (c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w)  # q_z(δ) ∘ q (A.48)
    if quat[0] < 0.0:
        quat = (-quat[0], -quat[1], -quat[2], -quat[3])
    return quat, wrap_angle(yaw_local + (yaw_fp_d - yaw_fp))  # (4.38)


def rebase_yaw(quat_fp_d: Array, yaw_fp_d: float, yaw_fp: float, yaw_local: float) -> tuple[Array, float]:
    """Desired attitude in the quadrotor's own local frame F_0i (4.38).

    ``quat_fp_d``/``yaw_fp_d``: desired attitude in F_Fp and its ZYX yaw;
    ``yaw_fp``: the quadrotor's actual yaw in F_Fp (ᶠᵖψ_i = ᵖψ_i);
    ``yaw_local``: its actual yaw ⁰ⁱψ_i from its own autopilot.
    Returns ``(⁰ⁱ𝔮ᵈ, ⁰ⁱψᵈ)`` with ``⁰ⁱψᵈ = ⁰ⁱψ + (ᶠᵖψᵈ − ᶠᵖψ)`` (4.38) and the
    roll and pitch of ``ᶠᵖ𝔮ᵈ`` (⁰ⁱφᵈ = ᶠᵖφᵈ, ⁰ⁱϑᵈ = ᶠᵖϑᵈ). Since the ZYX yaw
    is the outermost rotation, rebuilding the quaternion from those Euler
    angles equals ``q_z(δ) ∘ ᶠᵖ𝔮ᵈ`` with ``δ = ⁰ⁱψ − ᶠᵖψ``, computed that way.
    """
    w, x, y, z = (float(c) for c in quat_fp_d)
    quat, yaw = _rebase_yaw((w, x, y, z), float(yaw_fp_d), float(yaw_fp), float(yaw_local))
    return np.array(quat), yaw


def normalised_thrust(thrust: float, f_max: float) -> tuple[float, bool]:
    """``u_f = f_t / f_max`` (C.1) clipped to [0, 1]; returns ``(u_f, clipped)``."""
    u = thrust / f_max
    if u > 1.0:
        return 1.0, True
    if u < 0.0:
        return 0.0, True
    return u, False


@dataclass(frozen=True, slots=True)
class Setpoint:
    """One quadrotor's thrust/attitude setpoint (control vector uᵢ, 4.30)."""

    thrust: float  #: f_t,iᵈ [N] actually commanded (= u_f · f_max)
    u_f: float  #: normalised collective thrust in [0, 1] (C.1)
    f_max: float  #: f_max(V) used for u_f [N] (C.2)
    quat: Array  #: ⁰ⁱ𝔮ᵢᵈ in the quadrotor's local z-up frame, z-up body, w first (4.38)
    quat_fp: Array  #: ᶠᵖ𝔮ᵢᵈ in F_Fp (3.38)
    yaw: float  #: ⁰ⁱψᵢᵈ [rad]
    f: Array  #: (3,) the commanded thrust vector in F_Fp
    u_f_clipped: bool  #: u_f had to be clipped to [0, 1]


def setpoint(
    f_sat: Array,
    leg_dir: Array,
    beta: float,
    yaw_fp: float,
    yaw_local: float | None,
    f_max: float,
) -> Setpoint:
    """Setpoint of one quadrotor from its (already saturated) thrust vector in F_Fp.

    ``yaw_local=None`` means the local frame is F_Fp itself (no re-basing).
    """
    fx, fy, fz = np.asarray(f_sat, dtype=float).tolist()
    lx, ly, lz = np.asarray(leg_dir, dtype=float).tolist()
    thrust, u_f, quat, quat_fp, yaw, f_cmd, clipped = setpoint_f(
        (fx, fy, fz), (lx, ly, lz), beta, yaw_fp, yaw_local, f_max
    )
    return Setpoint(
        thrust=thrust,
        u_f=u_f,
        f_max=f_max,
        quat=np.array(quat),
        quat_fp=np.array(quat_fp),
        yaw=yaw,
        f=np.array(f_cmd),
        u_f_clipped=clipped,
    )


def setpoint_f(
    f_sat: Vec3, leg_dir: Vec3, beta: float, yaw_fp: float, yaw_local: float | None, f_max: float
) -> tuple[float, float, Quat, Quat, float, Vec3, bool]:
    """:func:`setpoint` on plain floats: ``(thrust, u_f, quat, quat_fp, yaw, f, u_f_clipped)``."""
    ft, x, y, z = _attitude_f(*f_sat, *leg_dir, beta)  # R = [x, y, z] (3.36–3.38)
    u_f, clipped = normalised_thrust(ft, f_max)
    thrust = u_f * f_max
    quat_fp = _quat_of_columns(x, y, z)
    yaw_fp_d = math.atan2(x[1], x[0])  # ZYX yaw of R (A.72)
    if yaw_local is None:
        quat, yaw = quat_fp, yaw_fp_d
    else:
        quat, yaw = _rebase_yaw(quat_fp, yaw_fp_d, yaw_fp, yaw_local)
    return thrust, u_f, quat, quat_fp, yaw, (z[0] * thrust, z[1] * thrust, z[2] * thrust), clipped
