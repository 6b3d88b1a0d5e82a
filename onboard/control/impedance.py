"""Impedance-based interaction law (thesis 3.3.1, eqs 3.25–3.31; decentralized
4.33–4.34; desired contact wrench 3.43–3.45; gains Table 4.5).

Desired impedance (3.25): ``Mᵈ(ν̇ᵈ − ν̇) + Bᵈ(νᵈ − ν) + Kᵈ ε_q = ε_τ`` with the
wrench tracking error ``ε_τ = −τ̂_e − τ_eᵈ`` (3.26). The auxiliary input
``u = ν̇ᵈ + (Mᵈ)⁻¹(Bᵈ(νᵈ − ν) + Kᵈ ε_q − ε_τ)`` (3.30, 4.34) enters
``τ = M u + C ν + g − τ̂_e`` (3.31, 4.33).

In steady state with a perfect estimate, ``Kᵈ ε_q = −(τ_e + τ_eᵈ)``: the robot
yields like a spring of stiffness Kᵈ to the external wrench, and with zero
stiffness (unknown position, Table 4.5) it drifts at ``ν = (Bᵈ)⁻¹ (τ_e + τ_eᵈ)``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from onboard.control.config import ImpedanceAxis, ImpedanceGains, expand

Array = NDArray[np.float64]

__all__ = ["ImpedanceLaw", "contact_force_estimate", "contact_force_estimate_f", "damping_ratio", "desired_wrench"]


class ImpedanceLaw:
    """Auxiliary input of the impedance law (3.30, 4.34)."""

    def __init__(self, gains: ImpedanceGains, n: int) -> None:
        g = gains
        axes = (g.position_xy, g.position_z, g.orientation_xy, g.orientation_z, g.legs)
        self.inv_mass = 1.0 / expand(*(a.mass for a in axes), n=n)
        self.damping = expand(*(a.damping for a in axes), n=n)
        self.stiffness = expand(*(a.stiffness for a in axes), n=n)

    def accel(self, eps: Array, nu: Array, nu_d: Array, nu_d_dot: Array, tau_e_hat: Array, tau_e_d: Array) -> Array:
        """``u`` (3.30 / 4.34) with ``ε_τ = −τ̂_e − τ_eᵈ`` (3.26)."""
        eps_tau = -tau_e_hat - tau_e_d
        return nu_d_dot + self.inv_mass * (self.damping * (nu_d - nu) + self.stiffness * eps - eps_tau)


def desired_wrench(R_p: Array, contact_force: float, extra: Array | None, n: int) -> Array:
    """``τ_eᵈ`` (6+n): the contact force ``ᵖf_p,eᵈ = [0, 0, f_cᵈ]`` along the platform
    normal (3.43), expressed in the world (flat) frame by ``R_p`` (3.44), plus
    an optional full desired wrench ``extra`` in the frames of (3.2)."""
    tau = np.zeros(6 + n) if extra is None else np.array(extra, dtype=float)
    tau[0:3] += R_p[:, 2] * contact_force
    return tau


def contact_force_estimate(R_p: Array, tau_e_hat: Array) -> float:
    """Estimated contact force exerted by the robot: ``−(R_pᵀ f̂_p,e)_z`` (3.45)."""
    return contact_force_estimate_f(tuple(R_p[:, 2].tolist()), tuple(tau_e_hat[0:3].tolist()))


def contact_force_estimate_f(r_z: tuple[float, float, float], f_e: tuple[float, float, float]) -> float:
    """:func:`contact_force_estimate` on floats: ``r_z`` the third column of R_p, ``f_e`` f̂_p,e (3.45)."""
    return -(r_z[0] * f_e[0] + r_z[1] * f_e[1] + r_z[2] * f_e[2])


def damping_ratio(axis: ImpedanceAxis) -> float:
    """``ζ = Bᵈ / (2 √(Kᵈ Mᵈ))`` of the desired impedance (3.42); inf without stiffness."""
    km = axis.stiffness * axis.mass
    return axis.damping / (2.0 * math.sqrt(km)) if km > 0 else math.inf
