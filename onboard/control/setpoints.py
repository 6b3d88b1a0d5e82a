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

from onboard.model.rotations import euler_zyx_to_quat, rot_to_euler_zyx, rot_to_quat

Array = NDArray[np.float64]

__all__ = ["Setpoint", "attitude_from_thrust", "normalised_thrust", "rebase_yaw", "saturate_thrusts", "setpoint"]

_TINY = 1e-9


def wrap_angle(a: float) -> float:
    """Angle wrapped to (−π, π]."""
    return math.pi - (math.pi - a) % (2.0 * math.pi)


def saturate_thrusts(f: Array, f_max: float, tilt_max: float) -> tuple[Array, Array]:
    """Project thrust vectors ``f`` (n, 3) onto the available thrust set.

    Returns ``(f_sat, saturated)`` with ``saturated`` a boolean (n,) array.
    """
    fz = f[:, 2]
    fxy = np.hypot(f[:, 0], f[:, 1])
    gamma = np.arctan2(fxy, fz)  # tilt from the vertical, in [0, π]
    out = f.copy()
    tilt = gamma > tilt_max
    if tilt.any():
        norm = np.hypot(fxy[tilt], fz[tilt])
        # Length of the projection onto the boundary ray; <= 0 means the polar cone.
        length = np.maximum(norm * np.cos(gamma[tilt] - tilt_max), 0.0)
        az = np.where(fxy[tilt] > _TINY, 1.0 / np.maximum(fxy[tilt], _TINY), 0.0)
        st, ct = math.sin(tilt_max), math.cos(tilt_max)
        out[tilt, 0] = length * st * f[tilt, 0] * az
        out[tilt, 1] = length * st * f[tilt, 1] * az
        out[tilt, 2] = length * ct
    mag = np.linalg.norm(out, axis=1)
    big = mag > f_max
    if big.any():
        out[big] *= (f_max / mag[big])[:, None]
    return out, tilt | big


def attitude_from_thrust(f: Array, leg_dir: Array, beta: float) -> tuple[float, Array]:
    """``(f_t, R)`` from a thrust vector and the unit leg direction, both in F_Fp (3.36–3.38).

    Degenerate cases stay finite: ``f ≈ 0`` gives ``z`` = vertical, and
    ``l ∥ z`` uses the horizontal x axis of F_Fp rotated into the plane ⟂ z.
    """
    fx, fy, fz = float(f[0]), float(f[1]), float(f[2])
    ft = math.sqrt(fx * fx + fy * fy + fz * fz)
    if ft > _TINY:
        z = (fx / ft, fy / ft, fz / ft)  # (3.36)
    else:
        z = (0.0, 0.0, 1.0)
    lx, ly, lz = float(leg_dir[0]), float(leg_dir[1]), float(leg_dir[2])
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
    R = np.array([[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]])  # (3.38)
    return ft, R


def rebase_yaw(R_fp_d: Array, yaw_fp: float, yaw_local: float) -> tuple[Array, float]:
    """Desired attitude in the quadrotor's own local frame F_0i (4.38).

    ``R_fp_d``: desired attitude in F_Fp; ``yaw_fp``: the quadrotor's actual
    yaw in F_Fp (ᶠᵖψ_i = ᵖψ_i); ``yaw_local``: its actual yaw ⁰ⁱψ_i measured by
    its own autopilot. Returns ``(⁰ⁱ𝔮ᵈ, ⁰ⁱψᵈ)``.
    """
    roll_d, pitch_d, yaw_fp_d = rot_to_euler_zyx(R_fp_d)
    yaw_d = wrap_angle(yaw_local + (yaw_fp_d - yaw_fp))  # (4.38)
    return euler_zyx_to_quat(roll_d, pitch_d, yaw_d), yaw_d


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
    ft, R = attitude_from_thrust(f_sat, leg_dir, beta)
    u_f, clipped = normalised_thrust(ft, f_max)
    thrust = u_f * f_max
    quat_fp = rot_to_quat(R)
    if yaw_local is None:
        quat, yaw = quat_fp, float(rot_to_euler_zyx(R)[2])
    else:
        quat, yaw = rebase_yaw(R, yaw_fp, yaw_local)
    f_cmd = R[:, 2] * thrust
    return Setpoint(
        thrust=thrust, u_f=u_f, f_max=f_max, quat=quat, quat_fp=quat_fp, yaw=yaw, f=f_cmd, u_f_clipped=clipped
    )
