"""Capacity margins of a four-leg FPR through the kernel (Gale dual) of the thrust-plane map.

The available wrench set is ``S = c₀ + M(Z₁ × … × Z₄)`` (paper eqs 38–44): the
product of the four in-plane slice polygons ``Z_i`` mapped by ``M = [P₁ … P₄]``
(6×8, ``P_i = A_i B_i``). A normal ``a`` of ``S`` pulls back to ``ψ = Mᵀa``,
which lies in the normal cone of a face of the product — per leg nothing (its
whole plane), one edge normal ``ν_s`` or the two normals of a vertex — and is
orthogonal to ``ker M`` (2-D, basis ``K``). So ``ψ = Σ λ_s ν_s`` (each ``ν_s``
in its leg's slot) with ``λ >= 0`` and ``Σ λ_s y_s = 0``, ``y_s = K_iᵀ ν_s ∈ R²``:
a facet is a positive circuit of three of these 2-D vectors whose legs give
three single edges (pattern (2,1,1,1)) or one edge and one vertex (2,2,1), and
``λ`` is three 2×2 determinants. With any ``z^p`` with ``M z^p = p − c₀`` the
facet's slack is ``Σ λ_s d_s`` (``d_s = ν_s·(z_s − z^p_i)``, the edge line's
offset from ``z^p``) and its normal ``a = Σ λ_s a_s``, ``a_s = (MMᵀ)⁻¹ P_i ν_s``.
The margins (eq. 46) are the minima over the facets, as in the general
enumeration (:mod:`onboard.wrench.facets`). A configuration that is not
generic (an ATS vertex on a limb-equilibrium plane, a slice that is not a
proper polygon, dependent planes) returns None: the caller takes the general
path.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from onboard.wrench.models import WrenchProblem
from onboard.wrench.thrust_set import ThrustSet

Array = NDArray[np.float64]

_TRIOS = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])  #: the edge legs when leg j is the plane
_PAIRS = np.array([(l, m) for l in range(4) for m in range(4) if l != m])  #: (edge leg, vertex leg) of (2, 2, 1)
_TOL = 1e-9  #: relative tolerance of the circuit signs (the sign tests' 1e-9)


def _slices(problem: WrenchProblem, ats: ThrustSet) -> tuple[Array, Array, Array, Array] | None:
    """Limb-equilibrium slices of the four legs, padded: CCW in-plane vertices ``Z`` (4, E, 2),
    the next vertex ``Zn`` (the first one after the last), a validity mask (4, E) and the plane
    bases (4, 3, 2); None if not generic (vertex on a plane, fewer than 3 vertices, flat)."""
    V = ats.vertices
    e0, e1 = ats.edges[:, 0], ats.edges[:, 1]
    U = problem.u
    uu = np.einsum("ij,ij->i", U, U)
    S = (V @ U.T - problem.c) * (1.0 / np.sqrt(uu))  # (nv, 4) signed distances [N]
    if np.any(np.abs(S) <= 1e-9 * ats.f_max):
        return None
    sa, sb = S[e0], S[e1]
    cr = ((sa > 0) != (sb > 0)).T  # (4, ne)
    m = cr.sum(axis=1)
    if np.any(m < 3):
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cr, (sa / (sa - sb)).T, 0.0)
    B = _plane_bases(U)  # (4, 3, 2)
    pts = V[e0][None] + t[..., None] * (V[e1] - V[e0])[None]  # (4, ne, 3)
    z = np.einsum("lex,lxj->lej", pts, B)
    cen = np.einsum("lej,le->lj", z, cr) / m[:, None]
    ang = np.where(cr, np.arctan2(z[..., 1] - cen[:, None, 1], z[..., 0] - cen[:, None, 0]), np.inf)
    order = np.argsort(ang, axis=1)
    E = int(m.max())
    Z = np.take_along_axis(z, order[:, :E, None], axis=1)  # (4, E, 2), valid first
    idx = np.arange(E)
    valid = idx[None, :] < m[:, None]
    nxt = np.where(idx[None, :] + 1 < m[:, None], idx[None, :] + 1, 0)
    Zn = np.take_along_axis(Z, nxt[..., None], axis=1)
    area2 = np.where(valid, Z[..., 0] * Zn[..., 1] - Zn[..., 0] * Z[..., 1], 0.0).sum(axis=1)
    if np.any(area2 <= 1e-10 * ats.f_max**2):
        return None
    return Z, Zn, valid, B


def _det2(u: Array, v: Array) -> Array:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _plane_bases(U: Array) -> Array:
    """Orthonormal bases (k, 3, 2) of the planes ``uᵀx = 0``, the rule of ``polytope.plane_basis``."""
    un = U / np.sqrt(np.einsum("ij,ij->i", U, U))[:, None]
    ab = np.abs(un)
    x, y, z = un[:, 0], un[:, 1], un[:, 2]
    kx = (ab[:, 0] <= ab[:, 1]) & (ab[:, 0] <= ab[:, 2])
    ky = ~kx & (ab[:, 1] <= ab[:, 2])
    zero = np.zeros_like(x)
    b1 = np.where(kx[:, None], np.stack([zero, z, -y], 1),
                  np.where(ky[:, None], np.stack([-z, zero, x], 1), np.stack([y, -x, zero], 1)))
    b1 = b1 / np.sqrt(np.einsum("ij,ij->i", b1, b1))[:, None]
    b2 = np.stack([y * b1[:, 2] - z * b1[:, 1], z * b1[:, 0] - x * b1[:, 2], x * b1[:, 1] - y * b1[:, 0]], 1)
    return np.stack([b1, b2], axis=-1)


_GRID: dict[int, tuple[Array, Array, Array]] = {}  #: generator indices of the (2,1,1,1) grid, per padded size


def _grid3(E: int) -> tuple[Array, Array, Array]:
    if E not in _GRID:
        ar = np.arange(E)
        tr = _TRIOS
        _GRID[E] = tuple(np.ascontiguousarray(np.broadcast_to(x, (4, E, E, E))).reshape(-1) for x in (
            (tr[:, 0, None] * E + ar)[:, :, None, None], (tr[:, 1, None] * E + ar)[:, None, :, None],
            (tr[:, 2, None] * E + ar)[:, None, None, :]))
    return _GRID[E]


def _circuits(lam: tuple[Array, Array, Array], gens: tuple[Array, Array, Array]) -> tuple[Array, Array, Array]:
    """Circuits of a grid whose three λ signs agree (within the sign tests' tolerance, generators
    scaled to unit ``y`` so that it is absolute; NaN padding fails both tests): their generators
    (K, 3) (``gens`` flat over the grid), the orientation ``σ`` (+1 unless only −λ passes) and
    whether both pass."""
    mn = np.minimum(np.minimum(lam[0], lam[1]), lam[2])
    mx = np.maximum(np.maximum(lam[0], lam[1]), lam[2])
    pos, neg = (mn > -_TOL).reshape(-1), (mx < _TOL).reshape(-1)
    fi = np.flatnonzero(pos | neg)
    g = np.stack([x[fi] for x in gens], axis=1)
    p_ = pos[fi]
    return g, np.where(p_, 1.0, -1.0), p_ & neg[fi]


def _four_circuits(problem: WrenchProblem, ats: ThrustSet
                   ) -> tuple[Array, tuple[Array, Array, Array], Array, Array, Array] | None:
    """The facets of a four-leg configuration as circuits (module docstring): generators ``g``
    (K, 3), oriented ``λ`` (three (K,)), slacks ``Σ λ d`` (K,), the generators' scaled normals
    ``a_s`` (4E, 6) and whether the circuit is near zero (both orientations pass); None if not generic."""
    if problem.A.shape[0] != 4:
        return None
    sl = _slices(problem, ats)
    if sl is None:
        return None
    Z, Zn, valid, B = sl
    A, U, c, p = problem.A, problem.u, problem.c, problem.p
    Pl = np.einsum("lwx,lxj->lwj", A, B)  # (4, 6, 2): P_i = A_i B_i
    M = np.transpose(Pl, (1, 0, 2)).reshape(6, 8)  # [P₁ … P₄]
    _, s, vt = np.linalg.svd(M)
    if s[5] <= 1e-9:
        return None  # flat wrench set: the general path reports it
    Kl = vt[6:].T.reshape(4, 2, 2)  # kernel of M, per leg
    if np.any(np.abs(_det2(Kl[:, :, 0], Kl[:, :, 1])) <= 1e-9):
        return None  # three of the planes dependent
    H = np.linalg.solve(M @ M.T, M)  # (6, 8): a = H ψ for ψ in the range of Mᵀ
    c0 = np.einsum("lwx,lx->w", A, U * (c / np.einsum("ij,ij->i", U, U))[:, None])
    zp = (H.T @ (p - c0)).reshape(4, 2)  # M z^p = p − c₀
    t = Zn - Z
    nu = np.stack([t[..., 1], -t[..., 0]], axis=-1)  # outward normals (CCW)
    Y = np.einsum("led,ldk->lek", nu, Kl)  # y_s = K_iᵀ ν_s
    inv = np.where(valid, 1.0, np.nan) / np.sqrt(np.einsum("led,led->le", Y, Y))  # unit y; NaN padding
    E = Y.shape[1]
    Yu = Y * inv[..., None]
    Dg = (np.einsum("led,led->le", nu, Z - zp[:, None, :]) * inv).reshape(-1)  # d_s = ν_s·(z_s − z^p_i), scaled
    Av = (np.einsum("led,wld->lew", nu, H.reshape(6, 4, 2)) * inv[..., None]).reshape(-1, 6)  # a_s = H ν_s, scaled
    # (2, 1, 1, 1): leg j's plane, an edge of each other leg (axes 1, 2, 3), their y positively dependent
    tr = _TRIOS
    ar = np.arange(E)
    y = [Yu[tr[:, 0]][:, :, None, None], Yu[tr[:, 1]][:, None, :, None], Yu[tr[:, 2]][:, None, None, :]]
    c1 = _circuits((_det2(y[1], y[2]), _det2(y[2], y[0]), _det2(y[0], y[1])), _grid3(E))
    # (2, 2, 1): two legs' planes, edge s of leg l (axis 1), leg m at vertex v (axis 2), between its edges v−1, v
    l_, m_ = _PAIRS[:, 0], _PAIRS[:, 1]
    last = valid.sum(axis=1) - 1
    pm = np.where(ar[None, :] == 0, last[:, None], ar[None, :] - 1)[m_]  # (12, E): the edge before vertex v
    gl, gp, gv = (l_[:, None] * E + ar)[:, :, None], (m_[:, None] * E + pm)[:, None, :], (m_[:, None] * E + ar)[:, None, :]
    Yf = Yu.reshape(-1, 2)
    ys = (Yf[gl], Yf[gp], Yf[gv])
    shape = (l_.shape[0], E, E)
    c2 = _circuits((_det2(ys[1], ys[2]), _det2(ys[2], ys[0]), _det2(ys[0], ys[1])),
                   tuple(np.broadcast_to(x, shape).reshape(-1) for x in (gl, gp, gv)))
    g, sg, both = (np.concatenate([x1, x2]) for x1, x2 in zip(c1, c2))
    g0, g1, g2 = g[:, 0], g[:, 1], g[:, 2]
    yx, yy = Yu[..., 0].reshape(-1), Yu[..., 1].reshape(-1)
    x0, x1, x2, y0, y1, y2 = yx[g0], yx[g1], yx[g2], yy[g0], yy[g1], yy[g2]
    l0, l1, l2 = sg * (x1 * y2 - y1 * x2), sg * (x2 * y0 - y2 * x0), sg * (x0 * y1 - y0 * x1)  # λ, oriented
    slack = l0 * Dg[g0] + l1 * Dg[g1] + l2 * Dg[g2]
    return g, (l0, l1, l2), slack, Av, both


def facet_rows_four(problem: WrenchProblem, ats: ThrustSet) -> tuple[Array, Array, Array] | None:
    """Facet normals ``a`` (K, 6), slacks ``b − a·p`` (K,) and the near-zero flags of
    :func:`_four_circuits` (for checks against the general enumeration); None if not generic."""
    fc = _four_circuits(problem, ats)
    if fc is None:
        return None
    g, lam, slack, Av, both = fc
    a = lam[0][:, None] * Av[g[:, 0]] + lam[1][:, None] * Av[g[:, 1]] + lam[2][:, None] * Av[g[:, 2]]
    return a, slack, both


def margins_four(problem: WrenchProblem, ats: ThrustSet) -> tuple[float, float, float] | None:
    """Signed (ζ, ζ_f, ζ_τ) of a four-leg configuration (eq. 46), or None if not generic."""
    fc = _four_circuits(problem, ats)
    if fc is None:
        return None
    g, (l0, l1, l2), slack, Av, both = fc
    if not g.shape[0]:
        return math.inf, math.inf, math.inf
    g0, g1, g2 = g[:, 0], g[:, 1], g[:, 2]
    Gf = (Av[:, 0:3] @ Av[:, 0:3].T).reshape(-1)  # force / moment Gram of the generators, flat
    Gm = (Av[:, 3:6] @ Av[:, 3:6].T).reshape(-1)
    # |a_f|², |a_m|² of a = Σ λ_k a_k from the generators' Gram entries (flat takes)
    nG = Av.shape[0]
    i00, i11, i22, i01, i02, i12 = g0 * (nG + 1), g1 * (nG + 1), g2 * (nG + 1), g0 * nG + g1, g0 * nG + g2, g1 * nG + g2
    q00, q11, q22, q01, q02, q12 = l0 * l0, l1 * l1, l2 * l2, 2.0 * l0 * l1, 2.0 * l0 * l2, 2.0 * l1 * l2
    nf2, nm2 = (np.maximum(F[i00] * q00 + F[i11] * q11 + F[i22] * q22 + F[i01] * q01 + F[i02] * q02 + F[i12] * q12, 0.0)
                for F in (Gf, Gm))
    an2 = nf2 + nm2
    fine = an2 > 1e-24 * max(float(an2.max(initial=0.0)), 1e-300)  # the general code's non-degenerate rows
    r = problem.r_p
    out = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for nrm2, m_k in ((nf2 + r * r * nm2, fine), (nf2, fine & (nf2 > 1e-18 * an2)), (nm2, fine & (nm2 > 1e-18 * an2))):
            q = slack / np.sqrt(nrm2)
            v = float(q[m_k].min(initial=math.inf))
            if both.any():  # a near-zero circuit: its other orientation too
                v = min(v, float((-q[m_k & both]).min(initial=math.inf)))
            out.append(v)
    return out[0], out[1], out[2]
