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
Every facet is among the candidates (enumerated by :mod:`onboard.wrench.facets`,
the all-edge pattern by runs of tangents instead of all ``E⁵`` combinations);
a sign test (each chosen edge must be its polygon's face in direction ``a``)
drops candidates that are not facets,
and ``b = h(a)`` keeps every remaining row a valid supporting half-space, so
the distance from an interior point to the boundary — the minimum over rows
of ``(b − aᵀp)/‖a‖`` — is exact. For ``n = 3`` the patterns are only
(plane, plane, edge): this is the ``W⁻¹`` construction of eq. (39).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.wrench.facets import facet_rows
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


def minkowski_hrep(mapped: list[Array], planes: list[Array], dims: list[int], zs: list[Array] | None = None) -> HRep:
    """Facets of ``⊕_i conv(mapped[i])`` in R⁶ (generalised hyperplane shifting).

    ``mapped[i]``: (m_i, 6) polygon vertices in counter-clockwise order;
    ``planes[i]``: (6, 2) image of the polygon's plane basis; ``dims[i]``: 2, 1
    or 0; ``zs[i]``: (m_i, 2) in-plane coordinates (for the outward edge normals).
    A candidate normal is kept only if every chosen polygon edge is the face of
    its polygon in that direction (sign test), i.e. only facets. The all-edge
    pattern is enumerated by angular runs (:mod:`onboard.wrench.facets`).
    """
    if any(d == 2 for d in dims) and zs is None:
        raise ValueError("in-plane coordinates are needed for 2-D summands")
    rows = facet_rows(mapped, planes, dims, list(zs) if zs is not None else [None] * len(dims))
    if rows is None:
        return HRep(np.zeros((0, 6)), np.zeros(0), False)
    return HRep(rows[0], rows[1], True)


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
