"""Exact H-representation of the platform's available wrench set.

With limb equilibrium every leg row of ``Jᵀf = g(q)`` involves only its own
thrust (``l y_iᵀ f_i = g_{6+i}``), so each multirotor's admissible thrusts
are the planar slice ``P_i = T ∩ {u_iᵀ f = c_i}`` of its ATS — a convex
polygon. The available platform wrench set is then the Minkowski sum

    S = ⊕_i A_i P_i ⊂ R⁶,  A_i ∈ R^{6×3},

which is the projection of the generalised set (paper eqs 38–44, thesis
5.30–5.32) computed without ``W⁻¹``, for any ``n >= 3``.

Facets (hyperplane shifting, Bouchard 2010, generalised from segments to
polygons): every facet normal of a Minkowski sum of polygons in R⁶ is
orthogonal to 5 independent generator directions, each summand giving its
whole plane (2 directions), one edge (1) or nothing (vertex). Enumerating
those patterns gives candidate normals ``a``; the support value
``h(a) = Σ_i max_k a·A_i p_ik`` makes ``aᵀw <= h(a)`` a supporting half-space.
Every facet is among the candidates; a sign test (each chosen edge must be
its polygon's face in direction ``a``) drops candidates that are not facets,
and ``b = h(a)`` keeps every remaining row a valid supporting half-space, so
the distance from an interior point to the boundary — the minimum over rows
of ``(b − aᵀp)/‖a‖`` — is exact. For ``n = 3`` the patterns are only
(plane, plane, edge): this is the ``W⁻¹`` construction of eq. (39).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.wrench.thrust_set import ThrustSet

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Polygon:
    """A planar slice of the ATS, vertices in counter-clockwise order.

    ``points = origin + z @ basis.T``; ``z`` are the in-plane coordinates.
    """

    points: Array  #: (m, 3) vertices in F_0 [N]
    z: Array  #: (m, 2) in-plane coordinates, counter-clockwise
    origin: Array  #: (3,) foot of the plane on the origin
    basis: Array  #: (3, 2) orthonormal basis of the slicing plane
    dim: int  #: 2 (polygon), 1 (segment), 0 (point) or -1 (empty)


def plane_basis(u: Array) -> Array:
    """Orthonormal (3, 2) basis of the plane ``uᵀx = 0``."""
    x, y, z = u / math.sqrt(float(u @ u))
    if abs(x) <= abs(y) and abs(x) <= abs(z):  # cross with e_x
        b1 = np.array([0.0, z, -y])
    elif abs(y) <= abs(z):
        b1 = np.array([-z, 0.0, x])
    else:
        b1 = np.array([y, -x, 0.0])
    b1 /= math.sqrt(float(b1 @ b1))
    b2 = np.array([y * b1[2] - z * b1[1], z * b1[0] - x * b1[2], x * b1[1] - y * b1[0]])
    return np.stack([b1, b2], axis=1)


def _polygon(pts: Array, origin: Array, B: Array, f_max: float, dedupe: bool) -> Polygon:
    if pts.shape[0] == 0:
        return Polygon(pts, np.zeros((0, 2)), origin, B, -1)
    z = (pts - origin) @ B
    if dedupe:  # a plane through a vertex meets several edges there
        key = np.round(z / (1e-7 * f_max)).astype(np.int64)
        _, idx = np.unique(key, axis=0, return_index=True)
        pts, z = pts[idx], z[idx]
    if pts.shape[0] == 1:
        return Polygon(pts, z, origin, B, 0)
    zc = z - z.mean(axis=0)
    order = np.argsort(np.arctan2(zc[:, 1], zc[:, 0]))
    pts, z, zc = pts[order], z[order], zc[order]
    if pts.shape[0] >= 3:
        zn = np.roll(z, -1, axis=0)
        area2 = float(np.sum(z[:, 0] * zn[:, 1] - zn[:, 0] * z[:, 1]))
        if area2 > 1e-10 * f_max**2:
            return Polygon(pts, z, origin, B, 2)
    # collinear: keep the two extreme points
    d = zc @ zc[int(np.argmax(np.einsum("ij,ij->i", zc, zc)))]
    keep = [int(np.argmin(d)), int(np.argmax(d))]
    return Polygon(pts[keep], z[keep], origin, B, 1)


def slice_thrust_set(ats: ThrustSet, u: Array, c: float) -> Polygon:
    """``T ∩ {uᵀf = c}`` (the limb-equilibrium slice of eq. 40 / 5.32)."""
    V = ats.vertices
    uu = float(u @ u)
    un = math.sqrt(uu)
    s = (V @ u - c) / un  # signed distances [N]
    tol = 1e-9 * ats.f_max
    B = plane_basis(u)
    origin = u * (c / uu)
    ea, eb = ats.edges[:, 0], ats.edges[:, 1]
    sa, sb = s[ea], s[eb]
    cross = ((sa > tol) & (sb < -tol)) | ((sa < -tol) & (sb > tol))
    sa, sb = sa[cross], sb[cross]
    Va = V[ea[cross]]
    pts = Va + (sa / (sa - sb))[:, None] * (V[eb[cross]] - Va)
    on = np.abs(s) <= tol
    dedupe = bool(on.any())
    if dedupe:
        pts = np.vstack([pts, V[on]])
    return _polygon(pts, origin, B, ats.f_max, dedupe)


@dataclass(frozen=True)
class HRep:
    """``{w ∈ R⁶ : A w <= b}`` with unit rows of ``A`` (possibly redundant rows)."""

    A: Array  #: (K, 6)
    b: Array  #: (K,)
    full_dim: bool  #: False if the set is flat (then every margin is 0)


def _complement(vectors: Array) -> Array:
    """Orthonormal basis (6, k) of the orthogonal complement of the rows of ``vectors``."""
    if vectors.shape[0] == 0:
        return np.eye(6)
    _, s, vt = np.linalg.svd(vectors)
    r = int(np.sum(s > 1e-10 * s[0]))
    return vt[r:].T


def _cofactor_normals(M: Array) -> Array:
    """Vector orthogonal to the k−1 rows of each (K, k−1, k) matrix (generalised cross product)."""
    K, km1, k = M.shape
    out = np.empty((K, k))
    cols = np.arange(k)
    for j in range(k):
        sub = M[:, :, cols != j]
        if km1 == 3:  # explicit 3×3 determinant (much faster than batched LU)
            a, b, c = sub[:, 0, 0], sub[:, 0, 1], sub[:, 0, 2]
            d, e, f = sub[:, 1, 0], sub[:, 1, 1], sub[:, 1, 2]
            g, h, i = sub[:, 2, 0], sub[:, 2, 1], sub[:, 2, 2]
            det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
        else:
            det = np.linalg.det(sub) if km1 > 0 else np.ones(K)
        out[:, j] = (-1.0) ** j * det
    return out


def _patterns(dims: list[int]) -> list[tuple[int, ...]]:
    """Type per summand (0 vertex, 1 edge, 2 plane), at most its own dim, summing to 5."""
    choices = [range(min(d, 2) + 1) if d >= 0 else range(1) for d in dims]
    return [p for p in itertools.product(*choices) if sum(p) == 5]


def _combo_normals(edge_sets: list[Array]) -> Array:
    """Normals in R^k orthogonal to one vector from each of the k−1 sets (all combinations).

    Returns (E_1, …, E_{k−1}, k); k = 2 or 4 (k = 6 is :func:`_signed_normals5`).
    """
    k = edge_sets[0].shape[1] if edge_sets else 0
    m = len(edge_sets)
    if m == 1:  # k = 2
        e = edge_sets[0]
        return np.stack([-e[:, 1], e[:, 0]], axis=1)
    g = np.meshgrid(*[np.arange(s.shape[0]) for s in edge_sets], indexing="ij")
    M = np.stack([s[ix.ravel()] for s, ix in zip(edge_sets, g)], axis=1)
    return _cofactor_normals(M).reshape(tuple(s.shape[0] for s in edge_sets) + (k,))


def _signed_normals5(edges: list[Array], outw: list[Array | None], tol: float = 1e-9) -> tuple[Array, Array]:
    """Facet normals orthogonal to one edge from each of 5 summands (pattern 1·1·1·1·1).

    The 6-D normal is ``N (c4 × c5)`` with ``N`` the complement of the first
    three edges and ``c4, c5`` the other two projected on it. The sign test
    (each edge must be its polygon's face in the normal's direction) is done in
    the 3-D complement coordinates, and only the normals that pass are built.
    Returns the normals (K, 6) and the chosen edge of each summand (K, 5).
    """
    g = np.meshgrid(*[np.arange(e.shape[0]) for e in edges[:3]], indexing="ij")
    gi = [ix.ravel() for ix in g]
    M3 = np.stack([e[ix] for e, ix in zip(edges[:3], gi)], axis=1)  # (K3, 3, 6)
    _, s, vt = np.linalg.svd(M3)
    N = np.transpose(vt[:, 3:, :], (0, 2, 1))  # (K3, 6, 3)
    ok3 = s[:, 2] > tol * s[:, 0]
    c4 = edges[3] @ N  # (K3, E4, 3)
    c5 = edges[4] @ N  # (K3, E5, 3)
    cr = np.cross(c4[:, :, None, :], c5[:, None, :, :])  # (K3, E4, E5, 3)
    crn = np.sqrt(np.einsum("kabj,kabj->kab", cr, cr))
    pos = np.broadcast_to(ok3[:, None, None], crn.shape).copy()
    pos &= crn > tol
    neg = pos.copy()
    for j in range(5):
        w = outw[j]
        if w is None:
            continue
        if j < 3:
            nw = np.einsum("kij,ki->kj", N, w[gi[j]])  # (K3, 3)
            sj = np.einsum("kabj,kj->kab", cr, nw)
            wn = np.linalg.norm(w[gi[j]], axis=1)[:, None, None]
        elif j == 3:
            nw = w @ N  # (K3, E4, 3)
            sj = np.einsum("kabj,kaj->kab", cr, nw)
            wn = np.linalg.norm(w, axis=1)[None, :, None]
        else:
            nw = w @ N  # (K3, E5, 3)
            sj = np.einsum("kabj,kbj->kab", cr, nw)
            wn = np.linalg.norm(w, axis=1)[None, None, :]
        lim = tol * crn * wn
        pos &= sj > -lim  # near-zero: keep both signs (valid half-spaces, see minkowski_hrep)
        neg &= sj < lim
    rows, idx = [], []
    for mask, sign in ((pos, 1.0), (neg, -1.0)):
        k, a4, a5 = np.nonzero(mask)
        if k.size:
            rows.append(sign * np.einsum("kij,kj->ki", N[k], cr[k, a4, a5]))
            idx.append(np.stack([gi[0][k], gi[1][k], gi[2][k], a4, a5], axis=1))
    if not rows:
        return np.zeros((0, 6)), np.zeros((0, 5), dtype=np.int64)
    return np.vstack(rows), np.vstack(idx)


def minkowski_hrep(mapped: list[Array], planes: list[Array], dims: list[int], zs: list[Array] | None = None) -> HRep:
    """Facets of ``⊕_i conv(mapped[i])`` in R⁶ (generalised hyperplane shifting).

    ``mapped[i]``: (m_i, 6) polygon vertices in counter-clockwise order;
    ``planes[i]``: (6, 2) image of the polygon's plane basis; ``dims[i]``: 2, 1
    or 0; ``zs[i]``: (m_i, 2) in-plane coordinates (for the outward edge normals).
    A candidate normal from a pattern is kept only if every chosen polygon edge
    is the face of its polygon in that direction (sign test), i.e. only facets.
    """
    n = len(mapped)
    dirs: list[Array] = []  # unit edge directions in R⁶
    outw: list[Array | None] = []  # R⁶ images of outward in-plane edge normals
    for i, (Q, d) in enumerate(zip(mapped, dims)):
        if d == 2:
            e = np.roll(Q, -1, axis=0) - Q
            z = zs[i] if zs is not None else None
            if z is None:
                raise ValueError("in-plane coordinates are needed for 2-D summands")
            t = np.roll(z, -1, axis=0) - z
            outw.append(np.stack([t[:, 1], -t[:, 0]], axis=1) @ planes[i].T)
        elif d == 1:
            e = (Q[1] - Q[0])[None, :]
            outw.append(None)
        else:
            e = np.zeros((0, 6))
            outw.append(None)
        nrm = np.linalg.norm(e, axis=1)
        dirs.append(e / np.where(nrm > 0, nrm, 1.0)[:, None])
    gens = [planes[i].T for i in range(n) if dims[i] == 2] + [dirs[i] for i in range(n) if dims[i] == 1]
    if not gens or np.linalg.matrix_rank(np.vstack(gens), tol=1e-9) < 6:
        return HRep(np.zeros((0, 6)), np.zeros(0), False)
    rows_a, rows_b = [], []
    for pat in _patterns(dims):
        fixed = [planes[i].T for i in range(n) if pat[i] == 2]
        C = _complement(np.vstack(fixed) if fixed else np.zeros((0, 6)))  # (6, k)
        free = [i for i in range(n) if pat[i] == 1]
        if C.shape[1] != len(free) + 1:
            continue  # planes not independent
        if len(free) == 5:  # no plane: C = I
            a, idx = _signed_normals5([dirs[i] for i in free], [outw[i] for i in free])
        else:
            a = _combo_normals([dirs[i] @ C for i in free]) @ C.T  # (E_1, …, 6)
            shape = a.shape[:-1]
            pos = np.ones(shape, dtype=bool)
            neg = np.ones(shape, dtype=bool)
            cond = False
            for ax, i in enumerate(free):
                w = outw[i]
                if w is None:
                    continue
                cond = True
                bshape = [1] * len(shape)
                bshape[ax] = w.shape[0]
                # dot each normal with the outward normal of its own edge on this axis
                sg = np.einsum("...j,...j->...", a, w.reshape(tuple(bshape) + (6,)))
                scale = 1e-9 * np.linalg.norm(w, axis=1).reshape(bshape)
                pos &= sg > -scale  # |s| ~ 0: the polygon's face is larger than the edge;
                neg &= sg < scale  # keep the (valid) half-space rather than risk losing a facet
            a = a.reshape(-1, 6)
            allidx = np.indices(shape).reshape(len(shape), -1).T
            if not cond:
                pos = neg = np.ones(a.shape[0], dtype=bool)
            pos, neg = pos.ravel(), neg.ravel()
            a = np.vstack([a[pos], -a[neg]])
            idx = np.vstack([allidx[pos], allidx[neg]])
        if a.shape[0] == 0:
            continue
        # support value from the faces: plane summands are constant on a, edge
        # summands are maximal on their chosen edge, the rest need a maximum
        b = np.zeros(a.shape[0])
        for j, i in enumerate(free):
            b += np.einsum("kj,kj->k", a, mapped[i][idx[:, j]])
        for i in range(n):
            if pat[i] == 2:
                b += a @ mapped[i][0]
            elif pat[i] == 0 and mapped[i].shape[0]:
                b += (a @ mapped[i].T).max(axis=1)
        rows_a.append(a)
        rows_b.append(b)
    a = np.vstack(rows_a)
    b = np.concatenate(rows_b)
    nrm = np.linalg.norm(a, axis=1)
    keep = nrm > 1e-12 * max(float(nrm.max(initial=0.0)), 1e-300)
    a, b = a[keep] / nrm[keep][:, None], b[keep] / nrm[keep]
    return HRep(a, b, True)


def product_hrep(polys: list[Polygon], A: Array) -> HRep | None:
    """``n = 3`` with three proper polygons: ``S`` is the image of ``P_1×P_2×P_3``
    under the invertible ``G = [A_1B_1, A_2B_2, A_3B_3]`` (6×6), so its facets are
    the polygons' edges mapped by ``G⁻ᵀ`` (the ``A_t W⁻¹`` of eq. 39).
    Returns None if ``G`` is (nearly) singular."""
    G = np.concatenate([A[i] @ P.basis for i, P in enumerate(polys)], axis=1)
    c0 = sum(A[i] @ P.origin for i, P in enumerate(polys))
    offs = []
    E = sum(P.z.shape[0] for P in polys)
    Z = np.zeros((6, E))
    col = 0
    for k, P in enumerate(polys):
        t = np.roll(P.z, -1, axis=0) - P.z
        nu = np.stack([t[:, 1], -t[:, 0]], axis=1)  # outward normals (CCW order)
        m = nu.shape[0]
        Z[2 * k : 2 * k + 2, col : col + m] = nu.T
        offs.append(np.einsum("ij,ij->i", nu, P.z))
        col += m
    try:
        a = np.linalg.solve(G.T, Z).T  # (E, 6)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(a)) or np.linalg.cond(G) > 1e12:
        return None
    b = np.concatenate(offs) + a @ c0
    nrm = np.sqrt(np.einsum("ij,ij->i", a, a))
    return HRep(a / nrm[:, None], b / nrm, True)


def wrench_hrep(polys: list[Polygon], A: Array) -> HRep:
    """Exact H-rep of ``⊕ A_i P_i``: the product shortcut for n = 3, else enumeration."""
    if len(polys) == 3 and all(P.dim == 2 for P in polys):
        h = product_hrep(polys, A)
        if h is not None:
            return h
    mapped = [P.points @ A[i].T for i, P in enumerate(polys)]
    planes = [A[i] @ P.basis for i, P in enumerate(polys)]
    return minkowski_hrep(mapped, planes, [P.dim for P in polys], [P.z for P in polys])
