"""Teleoperation reference: from χᵈ, χ̇ᵈ to qᵈ, νᵈ, ν̇ᵈ (thesis 4.3.1, eq. 4.26).

The teleoperable set (4.25), all in the flat platform frame F_Fp::

    χ = [ᶠᵖv_p (3), ᶠᵖψ̇_p, ᶠᵖϑ_p, ᶠᵖφ_p, θ_1..θ_n]      (length 6 + n)

The platform velocity and yaw rate are commanded by rate, pitch, roll and the
leg angles by value; χ̇ᵈ is the (low-pass filtered) derivative of χᵈ, so its
entries are ``[v̇ (3), ψ̈, ϑ̇, φ̇, θ̇ (n)]``.

The reference (4.3.1):

* ``qᵈ = [0₃, ᶠᵖ𝔮_pᵈ, θᵈ]`` with ``ᶠᵖR_pᵈ = R_y(ϑᵈ) R_x(φᵈ)`` — the position is
  unknown and its desired value is zero (the position error is zero);
* ``νᵈ = [ᶠᵖv_pᵈ, ᵖω_pᵈ, θ̇ᵈ]`` with ``ᵖω_pᵈ = D(φ_p, ϑ_p) η̇ᵈ`` (4.26, A.76/A.78),
  ``η̇ᵈ = [φ̇ᵈ, ϑ̇ᵈ, ψ̇ᵈ]``;
* ``ν̇ᵈ = [ᶠᵖv̇_pᵈ, ᵖω̇_pᵈ, 0]`` with ``ᵖω̇_pᵈ = Ḋ η̇ᵈ + D η̈ᵈ`` (4.26, A.81/A.82)
  and ``η̈ᵈ = [0, 0, ψ̈ᵈ]``: zero accelerations on roll, pitch and legs.

D and Ḋ are evaluated at the *measured* roll and pitch ``(φ_p, ϑ_p)`` as
(4.26) is printed; the angle rates inside Ḋ (A.82), which (4.26) leaves
implicit, are the desired ones ``(φ̇ᵈ, ϑ̇ᵈ)`` (no differentiated measurement
enters the feed-forward).

Saturation: desired leg angles outside ``[θ_min, θ_max]`` ⊂ (0°, 90°) (away
from the singular configurations, 3.32) and desired |roll|, |pitch| above
``roll_pitch_max`` are clipped; a clipped coordinate's desired rate is
zeroed when it points further out. :attr:`Reference.saturated` says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.control.config import ReferenceLimits
from onboard.model.rotations import euler_zyx_to_quat_f

Array = NDArray[np.float64]

__all__ = ["Reference", "approach_command", "make_chi", "reference_f", "teleop_reference"]

# Indices into χ (4.25).
V, YAW_RATE, PITCH, ROLL, THETA = slice(0, 3), 3, 4, 5, 6


def make_chi(v: ArrayLike, yaw_rate: float, pitch: float, roll: float, theta: ArrayLike) -> Array:
    """Assemble χ (4.25) = ``[v (3), ψ̇, ϑ, φ, θ (n)]`` (or χ̇ with the derivatives)."""
    return np.concatenate([np.asarray(v, float).reshape(3), [yaw_rate, pitch, roll], np.asarray(theta, float).ravel()])


@dataclass(frozen=True, slots=True)
class Reference:
    """Desired trajectory point (4.3.1)."""

    q_d: Array  #: (7+n,) qᵈ = [0₃, ᶠᵖ𝔮_pᵈ, θᵈ]
    nu_d: Array  #: (6+n,) νᵈ
    nu_d_dot: Array  #: (6+n,) ν̇ᵈ
    saturated: bool  #: some leg angle or roll/pitch reference was clipped


def _clip_value_rate(x: float, xd: float, lo: float, hi: float) -> tuple[float, float, bool]:
    if x < lo:
        return lo, max(xd, 0.0), True
    if x > hi:
        return hi, min(xd, 0.0), True
    return x, xd, False


def teleop_reference(
    chi_d: Array, chi_d_dot: Array, roll: float, pitch: float, limits: ReferenceLimits
) -> Reference:
    """qᵈ, νᵈ, ν̇ᵈ from χᵈ, χ̇ᵈ (4.26); ``roll``, ``pitch``: measured ᶠᵖφ_p, ᶠᵖϑ_p.

    ``chi_d`` and ``chi_d_dot`` are (6+n,) arrays in the order of (4.25)
    (see :func:`make_chi`); they are assumed finite (checked by the caller).
    """
    q_d, nu_d, nu_d_dot, saturated = reference_f(chi_d.tolist(), chi_d_dot.tolist(), roll, pitch, limits)
    return Reference(q_d=np.array(q_d), nu_d=np.array(nu_d), nu_d_dot=np.array(nu_d_dot), saturated=saturated)


def reference_f(
    chi: list[float], chi_dot: list[float], roll: float, pitch: float, limits: ReferenceLimits
) -> tuple[list[float], list[float], list[float], bool]:
    """:func:`teleop_reference` on plain floats: ``(qᵈ, νᵈ, ν̇ᵈ, saturated)`` as lists (4.26)."""
    n = len(chi) - 6
    rp = limits.roll_pitch_max
    phi_d, phi_dot_d, s1 = _clip_value_rate(chi[ROLL], chi_dot[ROLL], -rp, rp)
    th_d, th_dot_d, s2 = _clip_value_rate(chi[PITCH], chi_dot[PITCH], -rp, rp)
    psi_dot_d = chi[YAW_RATE]
    psi_ddot_d = chi_dot[YAW_RATE]

    theta_d = chi[THETA:]
    theta_dot_d = chi_dot[THETA:]
    lo, hi = limits.theta_min, limits.theta_max
    s3 = False
    for k in range(n):
        theta_d[k], theta_dot_d[k], clipped = _clip_value_rate(theta_d[k], theta_dot_d[k], lo, hi)
        s3 = s3 or clipped

    # unknown position: desired value zero (4.3.1); ᶠᵖR_pᵈ = R_y(ϑᵈ) R_x(φᵈ) (A.70)
    q_d = [0.0, 0.0, 0.0, *euler_zyx_to_quat_f(phi_d, th_d, 0.0), *theta_d]

    # D(φ, ϑ) (A.78) and Ḋ (A.82) at the measured roll/pitch, desired rates.
    sp, cp = math.sin(roll), math.cos(roll)
    st, ct = math.sin(pitch), math.cos(pitch)
    e0, e1, e2 = phi_dot_d, th_dot_d, psi_dot_d  # η̇ᵈ = [φ̇ᵈ, ϑ̇ᵈ, ψ̇ᵈ]
    w = (e0 - st * e2, cp * e1 + ct * sp * e2, -sp * e1 + ct * cp * e2)  # D η̇ᵈ (4.26)
    # Ḋ η̇ᵈ + D η̈ᵈ with η̈ᵈ = [0, 0, ψ̈ᵈ] (4.26)
    wd = (
        -ct * e1 * e2 - st * psi_ddot_d,
        -e0 * sp * e1 + (-e1 * st * sp + e0 * ct * cp) * e2 + ct * sp * psi_ddot_d,
        -e0 * cp * e1 + (-e1 * st * cp - e0 * ct * sp) * e2 + ct * cp * psi_ddot_d,
    )

    nu_d = [*chi[V], *w, *theta_dot_d]
    nu_d_dot = [*chi_dot[V], *wd, *([0.0] * n)]  # leg accelerations stay zero
    return q_d, nu_d, nu_d_dot, s1 or s2 or s3


def approach_command(
    p_target_xy: ArrayLike, yaw_target: float, lambda_p: float = 0.4, lambda_psi: float = 0.25
) -> tuple[Array, float]:
    """Proportional approach of a target seen from the platform (4.39).

    ``ᶠᵖv_p,x/y = λ_p ᶠᵖp_t,x/y`` and ``ᶠᵖψ̇_p = λ_ψ ᶠᵖψ_t`` with the target's
    relative position (x, y) and yaw in F_Fp; defaults are the thesis' gains
    (λ_p = 0.4, λ_ψ = 0.25). Returns the (x, y) velocity and the yaw rate to
    put into χᵈ; z velocity, attitude and legs stay with the operator.
    """
    return lambda_p * np.asarray(p_target_xy, dtype=float).reshape(2), lambda_psi * float(yaw_target)
