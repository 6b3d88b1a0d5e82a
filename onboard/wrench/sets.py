"""Low-dimensional views of the available wrench set (for plots and checks).

* ``force_projection`` / ``moment_projection`` — the AWS projected on force or
  moment (paper Fig. 7; thesis F_p, M_p of eq. 5.26 when limb equilibrium is
  off): vertices of ``⊕ A_i P_i`` restricted to 3 coordinates.
* ``static_force_set`` / ``static_moment_set`` — the slices F_p^s, M_p^s
  (thesis 5.30–5.34, paper Fig. 8): H-rep intersected with the other three
  coordinates fixed at the holding wrench, as vertices.
"""

from __future__ import annotations


import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from onboard.wrench.margins import WrenchSet
from onboard.wrench.models import WrenchProblem
from onboard.wrench.thrust_set import ThrustSet

Array = NDArray[np.float64]


def _minkowski_vertices(parts: list[Array]) -> Array:
    """Vertices of the Minkowski sum of 3-D point sets (pairwise sums, hull pruning)."""
    acc = parts[0]
    for P in parts[1:]:
        s = (acc[:, None, :] + P[None, :, :]).reshape(-1, 3)
        try:
            acc = s[ConvexHull(s).vertices]
        except QhullError:  # flat sum (degenerate): keep the points
            acc = np.unique(np.round(s, 12), axis=0)
    return acc


def _thrust_parts(problem: WrenchProblem, ws: WrenchSet | None, ats: ThrustSet) -> list[Array]:
    n = problem.A.shape[0]
    if ws is None:  # no limb equilibrium: the whole ATS per multirotor
        return [ats.vertices] * n
    return [P.points for P in ws.polygons]


def force_projection(problem: WrenchProblem, ats: ThrustSet, ws: WrenchSet | None = None) -> Array:
    """Vertices of the available force set (F_0) [N]; limb equilibrium iff ``ws`` given."""
    parts = _thrust_parts(problem, ws, ats)
    return _minkowski_vertices([P @ problem.A[i, 0:3].T for i, P in enumerate(parts)])


def moment_projection(problem: WrenchProblem, ats: ThrustSet, ws: WrenchSet | None = None) -> Array:
    """Vertices of the available moment set (F_p) [N m]; limb equilibrium iff ``ws`` given."""
    parts = _thrust_parts(problem, ws, ats)
    return _minkowski_vertices([P @ problem.A[i, 3:6].T for i, P in enumerate(parts)])


def _slice_vertices(ws: WrenchSet, keep: slice, fixed: slice) -> Array | None:
    if ws.hrep is None or not ws.hrep.full_dim:
        return None
    A, b = ws.hrep.A, ws.hrep.b
    p = ws.problem.p
    Ak = A[:, keep]
    bk = b - A[:, fixed] @ p[fixed]
    nz = np.linalg.norm(Ak, axis=1) > 1e-9
    if np.any(bk[~nz] < 0):
        return None
    Ak, bk = Ak[nz], bk[nz]
    inner = p[keep]
    if np.any(Ak @ inner >= bk):
        return None  # holding point not interior: no Chebyshev search here, report empty
    hs = HalfspaceIntersection(np.c_[Ak, -bk], inner)
    pts = hs.intersections
    return pts[ConvexHull(pts).vertices]


def static_force_set(ws: WrenchSet) -> Array | None:
    """Vertices of F_p^s (moment held at the gravity moment), or None if gravity is not held."""
    return _slice_vertices(ws, slice(0, 3), slice(3, 6))


def static_moment_set(ws: WrenchSet) -> Array | None:
    """Vertices of M_p^s (force held at the gravity force), or None if gravity is not held."""
    return _slice_vertices(ws, slice(3, 6), slice(0, 3))


__all__ = [
    "force_projection",
    "moment_projection",
    "nearest_boundary",
    "static_force_set",
    "static_moment_set",
]


def nearest_boundary(ws: WrenchSet, which: str) -> tuple[Array, Array, float] | None:
    """(holding point, its projection on the nearest facet, margin) in the
    force slice (``which="force"``, ζ_f) or moment slice (``"moment"``, ζ_τ) —
    the orange segments of paper Fig. 8. None if the set is empty or flat."""
    if ws.hrep is None or not ws.hrep.full_dim:
        return None
    keep = slice(0, 3) if which == "force" else slice(3, 6)
    A, b, p = ws.hrep.A, ws.hrep.b, ws.problem.p
    ak = A[:, keep]
    nk = np.linalg.norm(ak, axis=1)
    ok = nk > 1e-9
    slack = b - A @ p
    d = np.where(ok, slack / np.where(ok, nk, 1.0), np.inf)
    j = int(np.argmin(d))
    pt = p[keep].copy()
    return pt, pt + d[j] * ak[j] / nk[j], float(d[j])
