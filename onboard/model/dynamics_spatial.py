"""Inertia and Coriolis matrices in spatial-vector notation (Featherstone's
composite-rigid-body algorithm and Echeandia & Wensing's Coriolis-matrix
algorithm; thesis 2.5.3, eqs 2.46–2.85). Independent of :mod:`dynamics_rne`.

Spatial vectors are ``[angular; linear]`` in body coordinates. The platform
is a floating base whose "joint" maps ``ν₁:₆ = [v_p (world); ᵖω_p]`` to its
body twist ``ṽ_p = S_p ν₁:₆`` with ``S_p = [[0, 1], [R_pᵀ, 0]]`` (2.61).
The derivative the algorithm needs is that of the motion subspace seen from
the inertial frame, expressed in body coordinates,
``Ṡ_p = (d/dt)S_p + ṽ_p x S_p = [[0, [ω]x], [0, [R_pᵀ v_p]x]]``; its product
``Ṡ_p ν = [0; -ω × R_pᵀ v_p]`` is the true rate of ``ṽ_p`` (2.83) and the
resulting Coriolis matrix satisfies ``Ṁ = C + Cᵀ`` (2.65) for the
quasi-velocity ``ᵖω_p`` (checked in the tests). (2.82) as printed lacks the
``R_pᵀ`` and the ``[ω]x`` block, so it is exact only at ``R_p = 1``.
The base term is ``F₁,p = I_pᶜ Ṡ_p + B_pᶜ S_p`` (Echeandia's algorithm; the
thesis' listing repeats ``S_p`` in the first product).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.model.geometry import Frames
from onboard.model.vec import skew_rows
from onboard.model.params import RobotParams

Array = NDArray[np.float64]

_S_LEG = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # revolute about z (2.62)


def spatial_inertia(m: Array, ms: Array, I: Array) -> Array:
    """``Ĩ = [[I_O, [ms]x], [[ms]xᵀ, m 1]]`` (2.47), batched over leading axes."""
    shape = np.shape(m)
    X = np.zeros(shape + (6, 6))
    S = skew_rows(ms)
    X[..., 0:3, 0:3] = I
    X[..., 0:3, 3:6] = S
    X[..., 3:6, 0:3] = np.swapaxes(S, -1, -2)
    X[..., 3:6, 3:6] = np.asarray(m)[..., None, None] * np.eye(3)
    return X


def cross_motion(v: Array) -> Array:
    """``ṽ x`` (2.49), batched."""
    W, V = skew_rows(v[..., 0:3]), skew_rows(v[..., 3:6])
    X = np.zeros(v.shape[:-1] + (6, 6))
    X[..., 0:3, 0:3] = W
    X[..., 3:6, 0:3] = V
    X[..., 3:6, 3:6] = W
    return X


def cross_force(v: Array) -> Array:
    """``ṽ x*`` (2.48) = ``-(ṽ x)ᵀ``, batched."""
    return -np.swapaxes(cross_motion(v), -1, -2)


def cross_force_bar(f: Array) -> Array:
    """``f̃ x̄*`` with ``(f̃ x̄*) ṽ = (ṽ x*) f̃`` (2.69–2.70), batched."""
    Mt = -skew_rows(f[..., 0:3])  # [m]xᵀ
    Ft = -skew_rows(f[..., 3:6])  # [f]xᵀ
    X = np.zeros(f.shape[:-1] + (6, 6))
    X[..., 0:3, 0:3] = Mt
    X[..., 0:3, 3:6] = Ft
    X[..., 3:6, 0:3] = Ft
    return X


def coriolis_factor(v: Array, Ihat: Array) -> Array:
    """Body-level ``B̃(ṽ, Ĩ) = ½((ṽx*)Ĩ + (Ĩṽ)x̄* − Ĩ(ṽx))`` (2.68), batched."""
    Iv = np.einsum("...ij,...j->...i", Ihat, v)
    return 0.5 * (cross_force(v) @ Ihat + cross_force_bar(Iv) - Ihat @ cross_motion(v))


@dataclass(frozen=True)
class SpatialConstants:
    """Configuration-independent spatial quantities of one robot (computed once)."""

    I_p: Array  #: (6,6) platform spatial inertia (2.51)
    I_l: Array  #: (n,6,6) leg + multirotor spatial inertias (2.52)
    shift: Array  #: (n,6,6) ``[[1, 0], [-[ᵖr_PAi]x, 1]]``, the translation part of ⁱX_p


def spatial_constants(params: RobotParams) -> SpatialConstants:
    """Precompute :class:`SpatialConstants` (pass it to the functions below)."""
    n = params.n
    shift = np.tile(np.eye(6), (n, 1, 1))
    shift[:, 3:6, 0:3] = -skew_rows(params.r_pa)
    return SpatialConstants(
        I_p=spatial_inertia(np.asarray(params.m_p), params.ms_p, params.I_p),
        I_l=spatial_inertia(params.m, params.ms, params.I),
        shift=shift,
    )


def leg_motion_transforms(fr: Frames, sc: SpatialConstants) -> Array:
    """``ⁱX̃_p`` (motion, F_p → F_li), shape (n, 6, 6) (2.60).

    ``ⁱX_p = diag(E, E) [[1, 0], [-[ᵖr_PAi]x, 1]]`` with ``E = ᵖR_liᵀ``.
    """
    E = np.swapaxes(fr.R_l, -1, -2)
    D = np.zeros((E.shape[0], 6, 6))
    D[:, 0:3, 0:3] = E
    D[:, 3:6, 3:6] = E
    return D @ sc.shift


def _platform_S(R_p: Array) -> Array:
    """``S_p = [[0, 1], [R_pᵀ, 0]]`` (2.61)."""
    S = np.zeros((6, 6))
    S[0:3, 3:6] = np.eye(3)
    S[3:6, 0:3] = R_p.T
    return S


def _platform_subspace(R_p: Array, nu_p: Array) -> tuple[Array, Array]:
    """``S_p`` (2.61) and its derivative ``Ṡ_p = (d/dt)S_p + ṽ_p x S_p``.

    ``Ṡ_p = [[0, [ω]x], [0, [R_pᵀ v_p]x]]`` (see module docstring).
    """
    Sd = np.zeros((6, 6))
    Sd[0:3, 3:6] = skew_rows(nu_p[3:6])
    Sd[3:6, 3:6] = skew_rows(R_p.T @ nu_p[0:3])
    return _platform_S(R_p), Sd


def inertia_crba(params: RobotParams, fr: Frames, sc: SpatialConstants | None = None) -> Array:
    """``M(q)`` by the composite-rigid-body algorithm (2.53–2.63)."""
    sc = sc or spatial_constants(params)
    n = params.n
    S_p = _platform_S(fr.R_p)
    X = leg_motion_transforms(fr, sc)  # ⁱX_p
    Xt = np.swapaxes(X, -1, -2)  # ᵖX_i* = ⁱX_pᵀ
    I_l = sc.I_l
    F2 = I_l[:, :, 2]  # Ĩ_i S_i, (n,6)
    M = np.zeros((6 + n, 6 + n))
    idx = np.arange(n)
    M[6 + idx, 6 + idx] = F2[:, 2]  # S_iᵀ Ĩ_i S_i
    pF2 = np.einsum("kij,kj->ki", Xt, F2)  # ᵖF_i (2.57)
    M[0:6, 6:] = (S_p.T @ pF2.T)  # (2.63)
    M[6:, 0:6] = M[0:6, 6:].T
    Ic = sc.I_p + (Xt @ I_l @ X).sum(axis=0)  # (2.59)
    M[0:6, 0:6] = S_p.T @ Ic @ S_p
    return M


def inertia_coriolis(
    params: RobotParams, fr: Frames, nu: Array, sc: SpatialConstants | None = None
) -> tuple[Array, Array]:
    """``(M(q), C(q, ν))`` with ``Ṁ = C + Cᵀ`` (2.64–2.85)."""
    sc = sc or spatial_constants(params)
    n = params.n
    td = nu[6:]
    S_p, Sd_p = _platform_subspace(fr.R_p, nu[0:6])
    X = leg_motion_transforms(fr, sc)
    Xt = np.swapaxes(X, -1, -2)
    I_p, I_l = sc.I_p, sc.I_l

    v_p = S_p @ nu[0:6]  # ṽ_p
    v_l = X @ v_p  # ⁱX_p ṽ_p, (n,6)
    v_l[:, 2] += td  # + S_i θ̇_i (2.73)
    Sd_l = cross_motion(v_l)[:, :, 2]  # Ṡ_i = (ṽ_i x) S_i (2.81), (n,6)
    B_p = coriolis_factor(v_p, I_p)
    B_l = coriolis_factor(v_l, I_l)  # (n,6,6)

    F1 = np.einsum("kij,kj->ki", I_l, Sd_l) + B_l[:, :, 2]  # Ĩ Ṡ + B̃ S
    F2 = I_l[:, :, 2]  # Ĩ S
    F3 = B_l[:, 2, :]  # B̃ᵀ S
    M = np.zeros((6 + n, 6 + n))
    C = np.zeros((6 + n, 6 + n))
    idx = np.arange(n)
    C[6 + idx, 6 + idx] = F1[:, 2]
    M[6 + idx, 6 + idx] = F2[:, 2]
    pF1 = np.einsum("kij,kj->ki", Xt, F1)
    pF2 = np.einsum("kij,kj->ki", Xt, F2)
    pF3 = np.einsum("kij,kj->ki", Xt, F3)
    C[0:6, 6:] = S_p.T @ pF1.T  # (2.84)
    C[6:, 0:6] = (Sd_p.T @ pF2.T + S_p.T @ pF3.T).T
    M[0:6, 6:] = S_p.T @ pF2.T
    M[6:, 0:6] = M[0:6, 6:].T
    Ic = I_p + (Xt @ I_l @ X).sum(axis=0)  # (2.59)
    Bc = B_p + (Xt @ B_l @ X).sum(axis=0)  # (2.80)
    C[0:6, 0:6] = S_p.T @ (Ic @ Sd_p + Bc @ S_p)
    M[0:6, 0:6] = S_p.T @ Ic @ S_p
    return M, C


def coriolis_matrix(params: RobotParams, fr: Frames, nu: Array, sc: SpatialConstants | None = None) -> Array:
    """``C(q, ν)`` only (see :func:`inertia_coriolis`)."""
    return inertia_coriolis(params, fr, nu, sc)[1]
