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

Speed (the control loop calls :func:`inertia_coriolis` every step, on 6x6
matrices where numpy's per-call overhead dominates): everything linear in a
vector is one product with a constant map computed once in
:class:`SpatialConstants` — the cross-product matrices (2.48–2.49, 2.69),
``ⁱX_p`` as a function of ``ᵖR_li`` (2.60), and the body Coriolis factor
``B̃(ṽ, Ĩ) = Σ_k ṽ_k B̃(e_k, Ĩ)`` (2.68), bilinear in (ṽ, Ĩ) and so linear in
ṽ for a body's fixed Ĩ. The results equal the direct formulas to rounding
(pinned in ``tests/model/test_spatial_fast.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.model.geometry import Frames
from onboard.model.params import RobotParams
from onboard.model.vec import skew_map, skew_rows

Array = NDArray[np.float64]

_S_LEG = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # revolute about z (2.62)

# Constant maps v ↦ flattened 6x6 matrix (see onboard.model.vec.skew_map).
_CRM = skew_map((6, 6), 6, [(0, 0, 0, 1.0), (3, 0, 3, 1.0), (3, 3, 0, 1.0)])  # ṽx (2.49)
_CRF = skew_map((6, 6), 6, [(0, 0, 0, 1.0), (0, 3, 3, 1.0), (3, 3, 0, 1.0)])  # ṽx* = -(ṽx)ᵀ (2.48)
_CFB = skew_map((6, 6), 6, [(0, 0, 0, -1.0), (0, 3, 3, -1.0), (3, 0, 3, -1.0)])  # f̃x̄* (2.69–2.70)
#: ṽ_p ↦ Ṡ_p = [[0, [ω]x], [0, [R_pᵀ v_p]x]] with ṽ_p = [ω; R_pᵀ v_p] (module docstring)
_SD_P = skew_map((6, 6), 6, [(0, 3, 0, 1.0), (3, 3, 3, 1.0)])
_S_P0 = np.zeros((6, 6))
_S_P0[0:3, 3:6] = np.eye(3)
_S_P0.flags.writeable = False


def _cross6(v: Array, K: Array) -> Array:
    return (v @ K).reshape(v.shape[:-1] + (6, 6))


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
    """``ṽ x = [[[ω]x, 0], [[v]x, [ω]x]]`` (2.49), batched."""
    return _cross6(v, _CRM)


def cross_force(v: Array) -> Array:
    """``ṽ x*`` (2.48) = ``-(ṽ x)ᵀ = [[[ω]x, [v]x], [0, [ω]x]]``, batched."""
    return _cross6(v, _CRF)


def cross_force_bar(f: Array) -> Array:
    """``f̃ x̄*`` with ``(f̃ x̄*) ṽ = (ṽ x*) f̃`` (2.69–2.70), batched:
    ``[[[m]xᵀ, [f]xᵀ], [[f]xᵀ, 0]]`` for ``f̃ = [m; f]``."""
    return _cross6(f, _CFB)


def coriolis_factor(v: Array, Ihat: Array) -> Array:
    """Body-level ``B̃(ṽ, Ĩ) = ½((ṽx*)Ĩ + (Ĩṽ)x̄* − Ĩ(ṽx))`` (2.68), batched."""
    Iv = (Ihat @ v[..., None])[..., 0]
    return 0.5 * (cross_force(v) @ Ihat + cross_force_bar(Iv) - Ihat @ cross_motion(v))


@dataclass(frozen=True)
class SpatialConstants:
    """Configuration-independent spatial quantities of one robot (computed once)."""

    I_p: Array  #: (6,6) platform spatial inertia (2.51)
    I_l: Array  #: (n,6,6) leg + multirotor spatial inertias (2.52)
    shift: Array  #: (n,6,6) ``[[1, 0], [-[ᵖr_PAi]x, 1]]``, the translation part of ⁱX_p
    #: (n,9,36) ``ⁱX_p = (ᵖR_li.ravel() @ X_map[i]).reshape(6, 6)`` (2.60)
    X_map: Array
    B_p_map: Array  #: (6,36) ``B̃(ṽ, Ĩ_p) = (ṽ @ B_p_map).reshape(6, 6)`` (2.68)
    #: (n,6,42) per leg ``ṽ ↦ [B̃(ṽ, Ĩ_i) (36), Ĩ_i Ṡ_i + B̃(ṽ, Ĩ_i) S_i (6)]`` (2.68, 2.81)
    leg_map: Array
    M_legs: Array  #: (6+n, 6+n) zeros but the constant leg diagonal ``S_iᵀ Ĩ_i S_i``
    leg_diag: Array  #: (n,) flat indices of the leg diagonal (6+i, 6+i)


def spatial_constants(params: RobotParams) -> SpatialConstants:
    """Precompute :class:`SpatialConstants` (pass it to the functions below)."""
    n = params.n
    shift = np.tile(np.eye(6), (n, 1, 1))
    shift[:, 3:6, 0:3] = -skew_rows(params.r_pa)
    I_p = spatial_inertia(np.asarray(params.m_p), params.ms_p, params.I_p)
    I_l = spatial_inertia(params.m, params.ms, params.I)

    # ⁱX_p = diag(E, E) shift_i with E = ᵖR_liᵀ is linear in ᵖR_li: its image of
    # the unit matrix e_c e_dᵀ (E = e_d e_cᵀ) is row 3c + d of the map.
    X_map = np.empty((n, 9, 36))
    for c in range(3):
        for d in range(3):
            D = np.zeros((6, 6))
            D[d, c] = D[3 + d, 3 + c] = 1.0
            X_map[:, 3 * c + d, :] = (D @ shift).reshape(n, 36)

    unit = np.eye(6)
    B_p_map = coriolis_factor(unit, I_p).reshape(6, 36)  # row k: B̃(e_k, Ĩ_p)
    B_l = coriolis_factor(unit[None, :, :], I_l[:, None, :, :])  # (n, 6 (k), 6, 6)
    F1 = (I_l[:, None, :, :] @ cross_motion(unit)[None])[..., 2] + B_l[..., 2]  # Ĩ (e_k x) S + B̃ S
    leg_map = np.concatenate([B_l.reshape(n, 6, 36), F1], axis=-1)

    M_legs = np.zeros((6 + n, 6 + n))
    leg_diag = (6 + np.arange(n)) * (7 + n)
    M_legs.reshape(-1)[leg_diag] = I_l[:, 2, 2]  # S_iᵀ Ĩ_i S_i (2.63)
    return SpatialConstants(
        I_p=I_p, I_l=I_l, shift=shift, X_map=X_map, B_p_map=B_p_map, leg_map=leg_map, M_legs=M_legs,
        leg_diag=leg_diag,
    )


def leg_motion_transforms(fr: Frames, sc: SpatialConstants) -> Array:
    """``ⁱX̃_p`` (motion, F_p → F_li), shape (n, 6, 6) (2.60).

    ``ⁱX_p = diag(E, E) [[1, 0], [-[ᵖr_PAi]x, 1]]`` with ``E = ᵖR_liᵀ``,
    linear in ``ᵖR_li`` (``SpatialConstants.X_map``).
    """
    n = fr.R_l.shape[0]
    return (fr.R_l.reshape(n, 1, 9) @ sc.X_map).reshape(n, 6, 6)


def _platform_S(R_p: Array) -> Array:
    """``S_p = [[0, 1], [R_pᵀ, 0]]`` (2.61)."""
    S = _S_P0.copy()
    S[3:6, 0:3] = R_p.T
    return S


def _composite_inertia(sc: SpatialConstants, S_p: Array, X: Array, Xt: Array) -> tuple[Array, Array, Array]:
    """``M`` (2.63), ``I_pᶜ`` (2.59) and ``ᵖF₂,i = ᵖX_i* Ĩ_i S_i`` (2.57), shape (n, 6)."""
    XtI = Xt @ sc.I_l
    pF2 = XtI[:, :, 2]  # ᵖF_i (2.57)
    Ic = sc.I_p + (XtI @ X).sum(axis=0)  # (2.59)
    M = sc.M_legs.copy()  # S_iᵀ Ĩ_i S_i on the leg diagonal
    Mpl = pF2 @ S_p  # row i: (S_pᵀ ᵖF_i)ᵀ (2.63)
    M[6:, 0:6] = Mpl
    M[0:6, 6:] = Mpl.T
    M[0:6, 0:6] = (S_p.T @ Ic) @ S_p
    return M, Ic, pF2


def inertia_crba(params: RobotParams, fr: Frames, sc: SpatialConstants | None = None) -> Array:
    """``M(q)`` by the composite-rigid-body algorithm (2.53–2.63)."""
    sc = sc or spatial_constants(params)
    X = leg_motion_transforms(fr, sc)  # ⁱX_p
    return _composite_inertia(sc, _platform_S(fr.R_p), X, X.transpose(0, 2, 1))[0]


def inertia_coriolis(
    params: RobotParams, fr: Frames, nu: Array, sc: SpatialConstants | None = None
) -> tuple[Array, Array]:
    """``(M(q), C(q, ν))`` with ``Ṁ = C + Cᵀ`` (2.64–2.85)."""
    sc = sc or spatial_constants(params)
    n = params.n
    S_p = _platform_S(fr.R_p)
    X = leg_motion_transforms(fr, sc)  # ⁱX_p
    Xt = X.transpose(0, 2, 1)  # ᵖX_i* = ⁱX_pᵀ
    M, Ic, pF2 = _composite_inertia(sc, S_p, X, Xt)

    v_p = S_p @ nu[0:6]  # ṽ_p = [ω; R_pᵀ v_p]
    v_l = X @ v_p  # ⁱX_p ṽ_p, (n,6)
    v_l[:, 2] += nu[6:]  # + S_i θ̇_i (2.73)
    Sd_p = (v_p @ _SD_P).reshape(6, 6)  # Ṡ_p (module docstring)
    B_p = (v_p @ sc.B_p_map).reshape(6, 6)  # B̃_p (2.68)
    leg = (v_l[:, None, :] @ sc.leg_map)[:, 0, :]
    B_l = leg[:, 0:36].reshape(n, 6, 6)  # B̃_i (2.68)
    F1 = leg[:, 36:]  # Ĩ_i Ṡ_i + B̃_i S_i with Ṡ_i = (ṽ_i x) S_i (2.81)
    BX = B_l @ X
    pF1 = (Xt @ F1[:, :, None])[:, :, 0]
    pF3 = BX[:, 2, :]  # ᵖX_i* B̃_iᵀ S_i = (S_iᵀ B̃_i ⁱX_p)ᵀ
    Bc = B_p + (Xt @ BX).sum(axis=0)  # (2.80)

    C = np.zeros((6 + n, 6 + n))
    C.reshape(-1)[sc.leg_diag] = F1[:, 2]
    C[0:6, 6:] = (pF1 @ S_p).T  # (2.84)
    C[6:, 0:6] = pF2 @ Sd_p + pF3 @ S_p
    C[0:6, 0:6] = S_p.T @ (Ic @ Sd_p + Bc @ S_p)
    return M, C


def coriolis_matrix(params: RobotParams, fr: Frames, nu: Array, sc: SpatialConstants | None = None) -> Array:
    """``C(q, ν)`` only (see :func:`inertia_coriolis`)."""
    return inertia_coriolis(params, fr, nu, sc)[1]
