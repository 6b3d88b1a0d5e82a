"""Capacity margins of a four-leg FPR in one vectorised pass (no Python loop over patterns).

With n = 4 the facet patterns (paper eqs 38–44; :mod:`onboard.wrench.facets`)
are only (2, 1, 1, 1) — one leg's whole plane and one edge of each of the
other three, the normal in the 4-D complement of that plane — and (2, 2, 1),
two planes and one edge, the normal in a 2-D complement, the fourth leg at a
vertex. Both are computed for every choice of legs at once on padded edge
arrays, with the sign tests and tolerances of the general enumeration, and
the margins (eq. 46) are the minima over the facets found. A configuration
that is not generic (an ATS vertex on a limb-equilibrium plane, a slice that
is not a proper polygon, dependent planes) returns None: the caller takes
the general path.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from onboard.wrench.models import WrenchProblem
from onboard.wrench.polytope import plane_basis
from onboard.wrench.thrust_set import ThrustSet
from onboard.wrench.wedge import cofactor4, triple_signs

Array = NDArray[np.float64]

_TRIOS = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])  #: the edge legs when leg j is the plane
_PAIRS = np.array([(j, k) for j in range(4) for k in range(j + 1, 4)])  #: plane pairs
#: (pair, edge leg, vertex leg) of the (2, 2, 1) patterns
_P221 = np.array([(p, l, m) for p, (j, k) in enumerate(_PAIRS) for l in range(4) if l not in (j, k)
                  for m in range(4) if m not in (j, k, l)])


def _slices(problem: WrenchProblem, ats: ThrustSet) -> list[Array] | None:
    """CCW in-plane polygons of the four limb-equilibrium slices, or None if not generic."""
    V = ats.vertices
    e0, e1 = ats.edges[:, 0], ats.edges[:, 1]
    U = problem.u
    uu = np.einsum("ij,ij->i", U, U)
    S = (V @ U.T - problem.c) * (1.0 / np.sqrt(uu))  # (nv, 4) signed distances [N]
    if np.any(np.abs(S) <= 1e-9 * ats.f_max):
        return None
    sa, sb = S[e0], S[e1]
    cr = (sa > 0) != (sb > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cr, sa / (sa - sb), 0.0)
    zs = []
    for i in range(4):
        B = plane_basis(U[i])
        sel = cr[:, i]
        Va = V[e0[sel]]
        z = Va @ B + t[sel, i][:, None] * ((V[e1[sel]] - Va) @ B)
        m = z.shape[0]
        if m < 3:
            return None
        zc = z - z.sum(axis=0) / m
        z = z[np.argsort(np.arctan2(zc[:, 1], zc[:, 0]))]
        zn = np.concatenate([z[1:], z[:1]])
        if float(np.sum(z[:, 0] * zn[:, 1] - zn[:, 0] * z[:, 1])) <= 1e-10 * ats.f_max**2:
            return None
        zs.append(z)
    return zs


def margins_four(problem: WrenchProblem, ats: ThrustSet) -> tuple[float, float, float] | None:
    """Signed (ζ, ζ_f, ζ_τ) of a four-leg configuration (eq. 46), or None if not generic."""
    if problem.A.shape[0] != 4:
        return None
    zs = _slices(problem, ats)
    if zs is None:
        return None
    A, U, c = problem.A, problem.u, problem.c
    E = max(z.shape[0] for z in zs)
    Q = np.zeros((4, E, 6))  # mapped vertices, padded
    T = np.zeros((4, E, 6))  # unit edge directions
    W = np.zeros((4, E, 6))  # outward edge normals (not unit, as the general code)
    valid = np.zeros((4, E), dtype=bool)
    P = np.empty((4, 6, 2))  # plane images A_i B_i
    for i, z in enumerate(zs):
        B = plane_basis(U[i])
        P[i] = A[i] @ B
        origin = U[i] * (c[i] / float(U[i] @ U[i]))
        m = z.shape[0]
        Q[i, :m] = (origin + z @ B.T) @ A[i].T
        tz = np.roll(z, -1, axis=0) - z
        Ti = tz @ P[i].T
        T[i, :m] = Ti / np.linalg.norm(Ti, axis=1)[:, None]
        W[i, :m] = np.stack([tz[:, 1], -tz[:, 0]], axis=1) @ P[i].T
        valid[i, :m] = True
    Wn = np.linalg.norm(W, axis=2)
    if np.linalg.matrix_rank(np.concatenate(list(P), axis=1).T, tol=1e-9) < 6:
        return None  # flat wrench set: the general path reports it
    p = problem.p
    out = [math.inf, math.inf, math.inf]
    rows: list[tuple[Array, Array]] = []  #: (normals, slacks) of both patterns, minima taken once

    def take(a: Array, slack: Array) -> None:
        an = np.sqrt(np.einsum("kj,kj->k", a, a))
        ok = an > 1e-12
        a, slack, an = a[ok], slack[ok], an[ok]
        if not a.shape[0]:
            return
        nf = np.sqrt(np.einsum("kj,kj->k", a[:, 0:3], a[:, 0:3]))
        nm = np.sqrt(np.einsum("kj,kj->k", a[:, 3:6], a[:, 3:6]))
        r = problem.r_p
        out[0] = min(out[0], float(np.min(slack / np.sqrt(nf * nf + (r * nm) ** 2))))
        mf, mm = nf > 1e-9 * an, nm > 1e-9 * an
        if mf.any():
            out[1] = min(out[1], float(np.min(slack[mf] / nf[mf])))
        if mm.any():
            out[2] = min(out[2], float(np.min(slack[mm] / nm[mm])))

    # --- (2, 1, 1, 1): plane j, an edge of each of the other three legs
    _, s1, vt1 = np.linalg.svd(np.transpose(P, (0, 2, 1)))  # (4, 2, 6)
    if np.any(s1[:, -1] <= 1e-10 * s1[:, 0]):
        return None
    C = np.transpose(vt1[:, 2:, :], (0, 2, 1))  # (4, 6, 4): complement of each plane
    TC = np.einsum("led,jdc->jlec", T, C)  # (j, leg, E, 4)
    WC = np.einsum("led,jdc->jlec", W, C)
    jj = np.arange(4)[:, None]
    u = TC[jj, _TRIOS]  # (4, 3, E, 4)
    w = WC[jj, _TRIOS]
    x, v, z = u[:, 0], u[:, 1], u[:, 2]
    # sign tests of every edge triple as bivector pairings (onboard/wrench/wedge.py): three
    # batched matrix products; the normals are built only for the triples that pass
    signs = triple_signs(x, v, z, w[:, 0], w[:, 1], w[:, 2])
    pos = np.ones((4, E, E, E), dtype=bool)
    neg = pos.copy()
    for m, s_m in enumerate(signs):
        shape = (4,) + tuple(E if ax == m else 1 for ax in range(3))
        sc = (1e-9 * Wn[_TRIOS[:, m]]).reshape(shape)
        vm = valid[_TRIOS[:, m]].reshape(shape)
        pos &= (s_m > -sc) & vm
        neg &= (s_m < sc) & vm
    Qt = Q[_TRIOS]  # (4, 3, E, 6)
    Q0p = Q[:, 0] - p
    # only the facets get a 6-D normal and a slack (both orientations in one pass)
    ip, ineg = np.nonzero(pos), np.nonzero(neg)
    j, i1, i2, i3 = (np.concatenate([a_, b_]) for a_, b_ in zip(ip, ineg))
    if j.size:
        nck = cofactor4(x[j, i1], v[j, i2], z[j, i3])  # (K, 4), as facets._one_plane
        nck[ip[0].size:] *= -1.0
        a6 = np.einsum("kx,kdx->kd", nck, C[j])
        D = Qt[j, 0, i1] + Qt[j, 1, i2] + Qt[j, 2, i3] + Q0p[j]  # faces' vertex sum − p
        rows.append((a6, np.einsum("kd,kd->k", a6, D)))

    # --- (2, 2, 1): planes j, k, an edge of leg l, leg m at a vertex
    _, s2, vt2 = np.linalg.svd(np.concatenate([np.transpose(P[_PAIRS[:, 0]], (0, 2, 1)),
                                               np.transpose(P[_PAIRS[:, 1]], (0, 2, 1))], axis=1))  # (6, 4, 6)
    if np.any(s2[:, -1] <= 1e-10 * s2[:, 0]):
        return None
    C2 = np.transpose(vt2[:, 4:, :], (0, 2, 1))  # (6, 6, 2)
    pr, ll, mm_ = _P221[:, 0], _P221[:, 1], _P221[:, 2]
    Cp = C2[pr]  # (12, 6, 2)
    tau = np.einsum("ked,kdc->kec", T[ll], Cp)  # (12, E, 2)
    y = np.stack([-tau[..., 1], tau[..., 0]], axis=-1)  # rot90
    a2 = np.einsum("kec,kdc->ked", y, Cp)  # (12, E, 6)
    s_ = np.einsum("ked,ked->ke", a2, W[ll])
    sc = 1e-9 * Wn[ll]
    vl = valid[ll]
    pos2, neg2 = (s_ > -sc) & vl, (s_ < sc) & vl
    base = Q[ll] + (Q[_PAIRS[pr, 0], 0] + Q[_PAIRS[pr, 1], 0] - p)[:, None, :]  # (12, E, 6)
    fixed = np.einsum("ked,ked->ke", a2, base)
    # the vertex leg's support value max_k ±a·Q_mk (padded vertices repeat vertex 0)
    Qm = np.where(valid[mm_][:, :, None], Q[mm_], Q[mm_, 0][:, None, :])  # (12, E, 6)
    proj = np.einsum("ked,kvd->kev", a2, Qm)
    for mask, sign, h in ((pos2, 1.0, proj.max(axis=2)), (neg2, -1.0, (-proj).max(axis=2))):
        if mask.any():
            rows.append((sign * a2[mask], sign * fixed[mask] + h[mask]))
    if rows:
        take(np.concatenate([r_[0] for r_ in rows]), np.concatenate([r_[1] for r_ in rows]))
    return out[0], out[1], out[2]
